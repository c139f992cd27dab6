/**
 * Gateway ↔ browser websocket messages (docs/websocket-protocol.md).
 *
 * The types are generated from the gateway's pydantic models (contracts/ws.py →
 * frontend/ws-schema.json → generated/messages.ts, by `make openapi`); this module
 * only re-exports them under the names the UI uses and parses frames. Parsing is
 * deliberately light (type discriminator and the fields the UI reads); unknown
 * message types are ignored, as the protocol asks, so additive server changes
 * never break the page.
 */
import type { ClientMessage, EstopCommand, ProtocolStatus, SamplesMessage, ServerMessage, StateMessage } from './generated/messages';

export type {
  ClientMessage,
  Difficulty,
  DifficultyMessage,
  ErrorMessage,
  EventMessage,
  FaultInfo,
  FaultMessage,
  HelloMessage,
  PongMessage,
  ProtocolStatus,
  ReferenceMessage,
  RomCheckMessage,
  SamplesMessage,
  ServerMessage,
  StateMessage,
  CommsCounters,
  LoopHealth,
  OutboxStatus,
} from './generated/messages';
export {
  LIMB_POSITION_MAX_DEG,
  LIMB_VELOCITY_MAX_DPS,
  PROTOCOL_TEMPLATES,
  ROM_CHECK_MIN_SPAN_DEG,
  SAMPLE_CHANNELS,
  SCHEMA_VERSION,
} from './generated/constants';

export type RigKind = Extract<ServerMessage, { type: 'hello' }>['rig'];
/** `disconnected`: configured, but the link to the rig is down (it reconnects by itself). */
export type RigLifecycle = StateMessage['rig_state'];
export type StepKind = ProtocolStatus['step'];
export type RunnerStatus = ProtocolStatus['status'];
export type Mode = NonNullable<StateMessage['mode']>;
export type Direction = NonNullable<StateMessage['direction']>;
export type Pattern = NonNullable<StateMessage['pattern']>;
/** One channel of a samples batch: null where not available. */
export type Column = SamplesMessage['theta_1'];
export type EstopSource = NonNullable<EstopCommand['source']>;
/** What the UI sends: any browser → gateway message. */
export type ClientCommand = ClientMessage;

const KNOWN = new Set(['hello', 'samples', 'state', 'event', 'fault', 'error', 'pong', 'reference', 'rom_check', 'difficulty']);

/** Parse one text frame; null for anything that is not a known server message. */
export function parseServerMessage(text: string): ServerMessage | null {
  let value: unknown;
  try {
    value = JSON.parse(text);
  } catch {
    return null;
  }
  if (typeof value !== 'object' || value === null || Array.isArray(value)) return null;
  const type = (value as { type?: unknown }).type;
  if (typeof type !== 'string' || !KNOWN.has(type)) return null;
  if (type === 'samples') {
    const m = value as Partial<SamplesMessage>;
    if (!Array.isArray(m.t) || !Array.isArray(m.theta_1) || !Array.isArray(m.theta_2)) return null;
  }
  if (type === 'state') {
    const m = value as Partial<StateMessage>;
    if (typeof m.protocol !== 'object' || m.protocol === null) return null;
  }
  return value as ServerMessage;
}
