// Generated from frontend/ws-schema.json (contracts/ws.py) by scripts/generate-ws.mjs.
// Do not edit: change the pydantic models and run `make openapi`.
// Schema version 1.

// ---- gateway → browser

export type ServerMessage =
  | HelloMessage
  | SamplesMessage
  | StateMessage
  | EventMessage
  | FaultMessage
  | ErrorMessage
  | PongMessage
  | ReferenceMessage
  | DifficultyMessage
  | RomCheckMessage;

/**
 * First message on every connection.
 */
export interface HelloMessage {
  type: 'hello';
  schema_version: number;
  rig: 'sim' | 'serial';
  gateway_version: string;
  auth: 'none' | 'token' | 'cookie';
  sample_rate_hz: number;
  batch_hz: number;
  channels: string[];
}
/**
 * One batch of consecutive 1 kHz samples (written by the gateway's
 * ``encode_samples`` on the hot path; this model documents and validates the shape).
 *
 * ``seq`` counts batches per connection (a gap means batches were dropped
 * for this slow client); ``dropped`` is the number of samples this client
 * lost just before this batch. ``t`` in s (gateway clock), angles in °,
 * rates in °/s, ``duty`` in [−1, 1]; null where not available.
 */
export interface SamplesMessage {
  type: 'samples';
  seq: number;
  t: number[];
  theta_1: (number | null)[];
  theta_2: (number | null)[];
  theta_ref: (number | null)[];
  theta_upper: (number | null)[];
  theta_lower: (number | null)[];
  omega_1: (number | null)[];
  omega_2: (number | null)[];
  duty: (number | null)[];
  dropped: number;
}
/**
 * Slow-changing state, sent on change and at least every second.
 */
export interface StateMessage {
  type: 'state';
  t: number;
  rig_state: 'unconfigured' | 'inactive' | 'active' | 'disconnected' | 'finalized';
  fault: FaultInfo | null;
  /**
   * @maxItems 64
   */
  faults: FaultInfo[];
  master: number | null;
  mode: ('passive-driven' | 'active-assisted' | 'active-resisted') | null;
  direction: ('left-to-right' | 'right-to-left') | null;
  pattern: ('bimanual' | 'unilateral') | null;
  driver: ('virtual' | 'browser') | null;
  protocol: ProtocolStatus;
  outbox: OutboxStatus;
  loop: LoopHealth;
}
/**
 * A latched fault, as carried inside ``state``.
 */
export interface FaultInfo {
  reason: string;
  code: string;
  t: number;
  detail: string | null;
}
/**
 * Protocol runner progress. Indices are 0-based; None when idle.
 */
export interface ProtocolStatus {
  status: 'idle' | 'running' | 'paused' | 'stopped' | 'finished' | 'faulted';
  protocol: string | null;
  phase_index: number | null;
  phase_count: number;
  task_index: number | null;
  task_count: number;
  attempt: number;
  step: 'idle' | 'countdown' | 'practice' | 'task' | 'rest' | 'phase_rest' | 'done';
  countdown_s: number | null;
  last_score: number | null;
  recorded: boolean;
  session_id: string | null;
  difficulty: Difficulty | null;
  difficulty_reason: string | null;
}
/**
 * The adapted difficulty of a task: band d, speed v, peak scale s (SPEC §5, §8).
 *
 * d and v in the units of :class:`~training.schemas.TaskParameters`
 * (deg, deg/s); s is dimensionless (1 = the nominal peaks).
 */
export interface Difficulty {
  /**
   * band width d, deg
   */
  band_width_deg: number;
  /**
   * ramp speed v, deg/s
   */
  speed_dps: number;
  /**
   * amplitude scale s of the nominal peaks
   */
  peak_scale: number;
}
/**
 * Finished tasks waiting for upload, and those the backend refused for good.
 */
export interface OutboxStatus {
  count: number;
  oldest_age_s: number | null;
  rejected: number;
}
/**
 * Real-time loop health since the gateway started.
 */
export interface LoopHealth {
  ticks: number;
  overruns: number;
  lateness_p99_ms: number | null;
  comms: CommsCounters;
}
/**
 * Serial link health (all zero with the simulator).
 */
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
/**
 * Something happened at time ``t`` (gateway clock, same as samples' t).
 */
export interface EventMessage {
  type: 'event';
  event:
    | 'beep'
    | 'protocol_start'
    | 'protocol_end'
    | 'phase_start'
    | 'phase_end'
    | 'task_start'
    | 'task_end'
    | 'rest_start'
    | 'rest_end'
    | 'score'
    | 'retry'
    | 'paused'
    | 'resumed'
    | 'stopped'
    | 'estop'
    | 'reset'
    | 'mode_changed'
    | 'align';
  t: number;
  phase_index: number | null;
  task_index: number | null;
  attempt: number | null;
  score: number | null;
  passed: boolean | null;
  duration_s: number | null;
  message: string | null;
}
/**
 * The supervisor (or the firmware) latched a fault: both handles are free.
 */
export interface FaultMessage {
  type: 'fault';
  reason: string;
  code: string;
  t: number;
  detail: string | null;
  while_latched: boolean;
}
/**
 * A client message was rejected (see :class:`ProtocolError`).
 */
export interface ErrorMessage {
  type: 'error';
  message: string;
  field: string | null;
  command: string | null;
}
/**
 * Answer to ``ping``.
 */
export interface PongMessage {
  type: 'pong';
  id: number | string | null;
  t: number | null;
  server_t: number;
}
/**
 * The running task's whole band, sent once at its start, so the view can reveal
 * it with a short look-ahead (SPEC §5). Sample i is at t0 + i·dt (same clock as
 * samples' t), angles in degrees; decimated to 100 Hz (the view needs no more).
 */
export interface ReferenceMessage {
  type: 'reference';
  t0: number;
  dt: number;
  theta_upper: number[];
  theta_lower: number[];
}
/**
 * An adaptive phase set the next task's difficulty (SPEC §8, issue 16).
 *
 * Sent after a task's ``score`` event when the task made an adjustment.
 * ``difficulty`` is what task ``task_index`` of phase ``phase_index`` will
 * run at, ``previous`` what the finished task ran at (band d in °, speed v in
 * °/s, peak scale s). ``reason`` is for the therapist; ``patient_message`` is
 * calm and plain, for the training view. ``delta_k``: the adjustment's Δk
 * ([MIAO] Eq. 15), > 0 eases.
 */
export interface DifficultyMessage {
  type: 'difficulty';
  t: number;
  phase_index: number;
  task_index: number;
  difficulty: Difficulty;
  previous: Difficulty;
  direction: 'harder' | 'easier' | 'unchanged' | 'mixed';
  reason: string;
  patient_message: string;
  delta_k: number;
}
/**
 * A range-of-motion check: sent when it starts, up to 10 times a second while it
 * runs, and when it ends (captured, cancelled, or stopped by a fault). Angles in °:
 * ``angle_deg`` the checked handle now, ``min_deg``/``max_deg`` its extremes since
 * the start (null before the first sample), ``limit_min_deg``/``limit_max_deg`` the
 * rig's hard limits it ran inside. ``message``: why it ended, in words.
 */
export interface RomCheckMessage {
  type: 'rom_check';
  status: 'running' | 'captured' | 'cancelled' | 'faulted';
  side: 'left' | 'right';
  method: 'passive' | 'active';
  t: number;
  angle_deg: number | null;
  min_deg: number | null;
  max_deg: number | null;
  limit_min_deg: number;
  limit_max_deg: number;
  fault_code: string | null;
  message: string | null;
}

// ---- browser → gateway

export type ClientMessage =
  | EstopCommand
  | ResetCommand
  | StartProtocolCommand
  | PauseCommand
  | ResumeCommand
  | StopCommand
  | SetModeCommand
  | LimbInputCommand
  | SetDriverCommand
  | PingCommand
  | RenewCommand
  | RomCheckStartCommand
  | RomCheckCaptureCommand
  | RomCheckCancelCommand;
export type JsonValue = unknown;

/**
 * Stop now: the supervisor latches an e-stop fault (both handles free).
 */
export interface EstopCommand {
  type: 'estop';
  source?: 'button' | 'keyboard' | 'gamepad';
}
/**
 * Clear a latched fault. Needs ``confirm: true``; the supervisor still
 * refuses unless both handles are at rest inside their limits.
 */
export interface ResetCommand {
  type: 'reset';
  confirm: boolean;
}
/**
 * Start a session: a named protocol template, or an inline spec (validated
 * by the protocol runner against training's protocol schema).
 */
export interface StartProtocolCommand {
  type: 'start_protocol';
  protocol?: string | null;
  spec?: {
    [k: string]: JsonValue;
  } | null;
  subject_id?: string | null;
  session_id?: string | null;
}
export interface PauseCommand {
  type: 'pause';
}
export interface ResumeCommand {
  type: 'resume';
}
/**
 * Stop the protocol; the task in progress is kept and marked as cut short.
 */
export interface StopCommand {
  type: 'stop';
}
/**
 * Training mode for free practice / the next phase (SPEC §4).
 */
export interface SetModeCommand {
  type: 'set_mode';
  mode: 'passive-driven' | 'active-assisted' | 'active-resisted';
  direction: 'left-to-right' | 'right-to-left';
  pattern: 'bimanual' | 'unilateral';
}
/**
 * Interactive simulator: the browser drives the simulated active limb
 * (``side`` omitted: the active side given by the control direction).
 */
export interface LimbInputCommand {
  type: 'limb_input';
  position_deg?: number | null;
  velocity_dps?: number | null;
  side?: number | null;
}
/**
 * Simulator only: who moves the active limb — the virtual subject or the browser.
 *
 * ``limb_input`` also hands the limb to the browser; this switches it back.
 */
export interface SetDriverCommand {
  type: 'set_driver';
  driver: 'virtual' | 'browser';
}
/**
 * Liveness / round-trip check; answered with ``pong`` echoing id and t.
 */
export interface PingCommand {
  type: 'ping';
  id?: number | string | null;
  t?: number | null;
}
/**
 * A fresh ticket from the backend (``POST /api/v1/gateway/tickets``) for this
 * connection: same user, this gateway. Sent before the current one expires; a socket
 * whose ticket expires un-renewed is closed (4401). Ignored in development mode.
 */
export interface RenewCommand {
  type: 'renew';
  ticket: string;
}
/**
 * Start a range-of-motion check of one handle (therapist only, no protocol running).
 *
 * ``side``: ``left`` is terminal 1, ``right`` terminal 2. ``method``: ``passive``, the
 * therapist moves the subject's limb to each end; ``active``, the subject does. The
 * mirroring loop is open for the check (relay open, bridge off: neither handle is
 * driven) and the rig's hard position limits stay in force.
 */
export interface RomCheckStartCommand {
  type: 'rom_check_start';
  side: 'left' | 'right';
  method: 'passive' | 'active';
}
/**
 * End the running check and take its extremes (refused, naming the field, when
 * they span less than the minimum or leave the rig's limits; the check goes on).
 */
export interface RomCheckCaptureCommand {
  type: 'rom_check_capture';
}
/**
 * Abandon the running check (nothing is captured).
 */
export interface RomCheckCancelCommand {
  type: 'rom_check_cancel';
}
