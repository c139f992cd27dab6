/**
 * Gateway ↔ browser websocket messages (docs/websocket-protocol.md, schema v1).
 *
 * Hand-written mirror of gateway/stream/messages.py: the server is the
 * reference. Parsing here is deliberately light (type discriminator and the
 * fields the UI reads); unknown message types are ignored, as the protocol
 * asks, so additive server changes never break the page.
 */

export const SCHEMA_VERSION = 1;

export type RigKind = 'sim' | 'serial';
/** `disconnected`: configured, but the link to the rig is down (it reconnects by itself). */
export type RigLifecycle = 'unconfigured' | 'inactive' | 'active' | 'disconnected' | 'finalized';
export type StepKind = 'idle' | 'countdown' | 'practice' | 'task' | 'rest' | 'phase_rest' | 'done';
export type RunnerStatus = 'idle' | 'running' | 'paused' | 'stopped' | 'finished' | 'faulted';
export type Mode = 'passive-driven' | 'active-assisted' | 'active-resisted';
export type Direction = 'left-to-right' | 'right-to-left';
export type Pattern = 'bimanual' | 'unilateral';

export interface HelloMessage {
  type: 'hello';
  schema_version: number;
  rig: RigKind;
  gateway_version: string;
  auth: 'none' | 'token' | 'cookie';
  sample_rate_hz: number;
  batch_hz: number;
  channels: string[];
}

export type Column = (number | null)[];

export interface SamplesMessage {
  type: 'samples';
  seq: number;
  t: number[];
  theta_1: Column;
  theta_2: Column;
  theta_ref: Column;
  theta_upper: Column;
  theta_lower: Column;
  omega_1: Column;
  omega_2: Column;
  duty: Column;
  dropped: number;
}

export interface FaultInfo {
  reason: string;
  code: string;
  t: number;
  detail?: string | null;
}

export interface ProtocolStatus {
  status: RunnerStatus;
  protocol: string | null;
  phase_index: number | null;
  phase_count: number;
  task_index: number | null;
  task_count: number;
  attempt: number;
  step: StepKind;
  countdown_s: number | null;
  last_score: number | null;
  /** A backend session stands behind the run; false: a practice run, nothing is kept. */
  recorded?: boolean;
  session_id?: string | null;
}

export interface CommsCounters {
  frames: number;
  crc_errors: number;
  framing_errors: number;
  oversize: number;
  unknown_type: number;
  seq_gaps: number;
  frames_lost: number;
  stale: number;
}

export interface StateMessage {
  type: 'state';
  t: number;
  rig_state: RigLifecycle;
  fault: FaultInfo | null;
  /** Every fault since the last reset, in order; the first is `fault` (absent from older gateways). */
  faults?: FaultInfo[];
  master: 1 | 2 | null;
  mode: Mode | null;
  direction: Direction | null;
  pattern: Pattern | null;
  /** Simulator: who moves the active limb now (null on a real rig; absent from older gateways). */
  driver?: 'virtual' | 'browser' | null;
  protocol: ProtocolStatus;
  /** rejected: uploads the backend refused for good (kept on the rig, listed via GET /rigs/{id}/rejected). */
  outbox: { count: number; oldest_age_s: number | null; rejected?: number };
  loop: { ticks: number; overruns: number; lateness_p99_ms: number | null; comms: CommsCounters };
}

export interface EventMessage {
  type: 'event';
  /** A documented kind (beep, task_start, score, retry, …) or a newer one. */
  event: string;
  t: number;
  phase_index?: number | null;
  task_index?: number | null;
  attempt?: number | null;
  score?: number | null;
  passed?: boolean | null;
  duration_s?: number | null;
  message?: string | null;
}

export interface FaultMessage {
  type: 'fault';
  reason: string;
  code: string;
  t: number;
  detail?: string | null;
  /** Another fault was already latched: this one is reported, the latched one stays the cause. */
  while_latched?: boolean;
}

export interface ErrorMessage {
  type: 'error';
  message: string;
  field: string | null;
  command: string | null;
}

export interface PongMessage {
  type: 'pong';
  id?: number | string | null;
  t?: number | null;
  server_t: number;
}

/**
 * Proposed additive message (not yet sent by the gateway): the whole band of
 * the task about to start, so the view can reveal it with a look-ahead
 * (SPEC §5). Sample i is at t0 + i·dt (gateway clock, s), angles in °.
 */
export interface ReferenceMessage {
  type: 'reference';
  t0: number;
  dt: number;
  theta_upper: Column;
  theta_lower: Column;
}

export type ServerMessage =
  | HelloMessage
  | SamplesMessage
  | StateMessage
  | EventMessage
  | FaultMessage
  | ErrorMessage
  | PongMessage
  | ReferenceMessage;

const KNOWN = new Set(['hello', 'samples', 'state', 'event', 'fault', 'error', 'pong', 'reference']);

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

// ------------------------------------------------------------- commands
export type EstopSource = 'button' | 'keyboard' | 'gamepad';

export type ClientCommand =
  | { type: 'estop'; source: EstopSource }
  | { type: 'reset'; confirm: true }
  | { type: 'start_protocol'; protocol: string; subject_id?: string; session_id?: string }
  | { type: 'start_protocol'; spec: Record<string, unknown>; subject_id?: string }
  | { type: 'start_protocol'; session_id: string; protocol?: string }
  | { type: 'pause' }
  | { type: 'resume' }
  | { type: 'stop' }
  | { type: 'set_mode'; mode: Mode; direction: Direction; pattern: Pattern }
  | { type: 'set_driver'; driver: 'virtual' | 'browser' }
  | { type: 'limb_input'; position_deg: number; side?: 1 | 2 }
  | { type: 'limb_input'; velocity_dps: number; side?: 1 | 2 }
  | { type: 'ping'; id?: number | string; t?: number }
  | { type: 'renew'; ticket: string };

/** Limits of limb_input (gateway LIMB_POSITION_MAX_DEG / LIMB_VELOCITY_MAX_DPS). */
export const LIMB_POSITION_MAX_DEG = 360;
export const LIMB_VELOCITY_MAX_DPS = 1000;

export const PROTOCOL_TEMPLATES = ['quick-demo', 'training-1', 'training-2', 'training-3'] as const;
