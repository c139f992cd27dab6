/**
 * LiveClient: one websocket to the rig's gateway (docs/websocket-protocol.md).
 *
 * - `samples` go straight into a preallocated {@link SampleRing}; they never
 *   notify React (the canvas reads the ring on its own animation frame).
 * - Slow-changing things (connection, hello, state, fault, score, errors) live
 *   in a small immutable snapshot; `subscribe` + `getSnapshot` fit React's
 *   useSyncExternalStore.
 * - Events are also handed to `onEvent` listeners (beeps).
 * - Reconnects with a capped backoff; a schema version it does not know is
 *   shown and not retried. While it retries the status stays `closed` (the
 *   rig is offline) rather than flickering through `connecting`.
 * - A gateway that refuses this page's origin says so (an `error` frame, then
 *   close code 4403): `refusedOrigin` names it, since a browser is told
 *   nothing about a refused handshake.
 */
import { SampleRing } from './ring';
import { ReferencePreview } from './reveal';
import {
  SCHEMA_VERSION,
  parseServerMessage,
  type ClientCommand,
  type DifficultyMessage,
  type ErrorMessage,
  type EventMessage,
  type FaultInfo,
  type HelloMessage,
  type RomCheckMessage,
  type ServerMessage,
  type StateMessage,
} from './protocol';

export type ConnectionStatus = 'idle' | 'connecting' | 'open' | 'closed' | 'incompatible';

/** The gateway's close code for "this page's origin is not allowed" (docs/websocket-protocol.md §4.8). */
export const CLOSE_ORIGIN_REFUSED = 4403;
/** The connection's ticket expired without a `renew` (reconnecting fetches a fresh one). */
export const CLOSE_TICKET_EXPIRED = 4401;
/** The login the ticket was issued under has ended (signed out, deactivated). */
export const CLOSE_LOGIN_ENDED = 4410;

export interface ScoreInfo {
  score: number;
  passed: boolean;
  phaseIndex: number | null;
  taskIndex: number | null;
  attempt: number | null;
  /** The runner asked for this task again (score below the pass line). */
  retry: boolean;
  /** Gateway time of the score event. */
  t: number;
  /** A practice run (not held to the pass line). */
  practice: boolean;
}

export interface LiveSnapshot {
  connection: ConnectionStatus;
  /** Why the connection is not open (for people: the therapist's detail). */
  connectionMessage: string | null;
  /** The origin the gateway refused (close 4403), until a connection opens. */
  refusedOrigin: string | null;
  /** The websocket URL last tried, without its query (no ticket). */
  gatewayUrl: string | null;
  hello: HelloMessage | null;
  state: StateMessage | null;
  /** The latched fault: from `state.fault`, or the last `fault` message until a state says otherwise. */
  fault: FaultInfo | null;
  /** Every fault since the last reset, the latched one first; later ones never replace it. */
  faults: FaultInfo[];
  /** Last task's score, shown after the task until the next one starts. */
  score: ScoreInfo | null;
  /** Last rejected command. */
  error: ErrorMessage | null;
  /** Last change of difficulty in an adaptive phase (SPEC §8), until the next protocol starts. */
  difficulty: DifficultyMessage | null;
  lastEvent: EventMessage | null;
  /** Message of the last `align` / free-text event (e.g. "bring both handles to 0°"). */
  notice: string | null;
  /** Bumped on each state message (the countdown anchors on it). */
  stateSeq: number;
  /** The last range-of-motion check this connection heard of (running, captured, …). */
  romCheck: RomCheckMessage | null;
}

const INITIAL: LiveSnapshot = {
  connection: 'idle',
  connectionMessage: null,
  refusedOrigin: null,
  gatewayUrl: null,
  hello: null,
  state: null,
  fault: null,
  faults: [],
  score: null,
  error: null,
  difficulty: null,
  lastEvent: null,
  notice: null,
  stateSeq: 0,
  romCheck: null,
};

export interface SocketLike {
  readyState: number;
  send(data: string): void;
  close(code?: number, reason?: string): void;
  onopen: ((ev: Event) => void) | null;
  onclose: ((ev: CloseEvent) => void) | null;
  onerror: ((ev: Event) => void) | null;
  onmessage: ((ev: MessageEvent) => void) | null;
}

export interface LiveClientOptions {
  /** Resolves the URL to open (may fetch a ticket each time, and say how long it lasts). */
  url: () => Promise<string | { url: string; expiresInS?: number }>;
  /**
   * A fresh ticket for the open connection, sent as `renew` halfway through the
   * current one's life so the gateway never closes the socket for expiry (4401).
   */
  renew?: () => Promise<{ ticket: string; expiresInS: number } | null>;
  /** Ring capacity in samples (default 30 s at 1 kHz). */
  capacity?: number;
  /** Factory for the socket (tests inject a fake). */
  socket?: (url: string) => SocketLike;
  reconnect?: boolean;
  maxBackoffMs?: number;
}

const OPEN = 1;

export class LiveClient {
  readonly ring: SampleRing;
  /** The whole band of the current task, when the gateway sends it in advance. */
  preview: ReferencePreview | null = null;
  /** Batches received (for tests and the bench). */
  batches = 0;
  /** Sequence gaps seen (slow client). */
  seqGaps = 0;

  private snap: LiveSnapshot = INITIAL;
  private listeners = new Set<() => void>();
  private eventListeners = new Set<(e: EventMessage) => void>();
  private ws: SocketLike | null = null;
  private lastSeq = -1;
  private stopped = true;
  private backoffMs = 500;
  private timer: ReturnType<typeof setTimeout> | null = null;
  private renewTimer: ReturnType<typeof setTimeout> | null = null;
  /** Lifetime of the ticket the current connection was opened with (s), if known. */
  private ticketTtlS: number | null = null;
  private readonly opts: LiveClientOptions;

  constructor(opts: LiveClientOptions) {
    this.opts = opts;
    this.ring = new SampleRing(opts.capacity ?? 30_000);
  }

  // ---------------------------------------------------------------- store
  subscribe = (listener: () => void): (() => void) => {
    this.listeners.add(listener);
    return () => this.listeners.delete(listener);
  };

  getSnapshot = (): LiveSnapshot => this.snap;

  onEvent(listener: (e: EventMessage) => void): () => void {
    this.eventListeners.add(listener);
    return () => this.eventListeners.delete(listener);
  }

  private update(patch: Partial<LiveSnapshot>): void {
    this.snap = { ...this.snap, ...patch };
    for (const l of this.listeners) l();
  }

  // ------------------------------------------------------------ lifecycle
  start(): void {
    if (!this.stopped) return;
    this.stopped = false;
    void this.open();
  }

  stop(): void {
    this.stopped = true;
    if (this.timer !== null) clearTimeout(this.timer);
    this.timer = null;
    this.cancelRenew();
    const ws = this.ws;
    this.ws = null;
    if (ws) {
      ws.onclose = null;
      ws.onmessage = null;
      ws.close(1000, 'page closed');
    }
    this.update({ connection: 'closed', connectionMessage: null });
  }

  private async open(): Promise<void> {
    if (this.stopped) return;
    // A retry keeps saying why the last attempt failed until this one succeeds.
    if (this.snap.connection !== 'closed') this.update({ connection: 'connecting', connectionMessage: null });
    let url: string;
    try {
      const target = await this.opts.url();
      url = typeof target === 'string' ? target : target.url;
      this.ticketTtlS = typeof target === 'string' ? null : (target.expiresInS ?? null);
    } catch (err) {
      this.scheduleReconnect(`Cannot find the rig: ${err instanceof Error ? err.message : String(err)}`);
      return;
    }
    if (this.stopped) return;
    let ws: SocketLike;
    try {
      ws = (this.opts.socket ?? ((u: string) => new WebSocket(u) as unknown as SocketLike))(url);
    } catch (err) {
      this.scheduleReconnect(`Cannot open ${url}: ${err instanceof Error ? err.message : String(err)}`);
      return;
    }
    this.ws = ws;
    this.lastSeq = -1;
    this.update({ gatewayUrl: withoutQuery(url) });
    ws.onmessage = (ev: MessageEvent) => {
      if (typeof ev.data === 'string') this.handleText(ev.data);
    };
    ws.onopen = () => {
      this.backoffMs = 500;
    };
    ws.onerror = () => {
      /* onclose follows and carries the story */
    };
    ws.onclose = (ev: CloseEvent) => {
      if (this.ws !== ws) return;
      this.ws = null;
      this.cancelRenew();
      if (this.snap.connection === 'incompatible') return;
      if (ev.code === CLOSE_LOGIN_ENDED) {
        this.scheduleReconnect('You were signed out. Sign in again to see the rig.');
        return;
      }
      if (ev.code === CLOSE_ORIGIN_REFUSED) {
        const origin = refusedOriginOf(ev.reason);
        this.update({ refusedOrigin: origin });
        this.scheduleReconnect(
          `The rig's gateway refused this page's origin ${origin}: add it to DUET_GATEWAY_ALLOWED_ORIGINS where the gateway runs, then restart the gateway.`,
        );
        return;
      }
      const why = ev.reason ? `${ev.reason} (${ev.code})` : `connection lost (${ev.code})`;
      this.scheduleReconnect(`Rig connection closed: ${why}`);
    };
  }

  // ------------------------------------------------------------- tickets
  private cancelRenew(): void {
    if (this.renewTimer !== null) clearTimeout(this.renewTimer);
    this.renewTimer = null;
  }

  /** Renew halfway through the ticket's life (a failed fetch tries again sooner). */
  private scheduleRenew(ttlS: number): void {
    this.cancelRenew();
    if (!this.opts.renew) return;
    const ws = this.ws;
    this.renewTimer = setTimeout(() => {
      this.renewTimer = null;
      void this.renewNow(ws, ttlS);
    }, Math.max(1000, (ttlS * 1000) / 2));
  }

  private async renewNow(ws: SocketLike | null, ttlS: number): Promise<void> {
    let fresh: { ticket: string; expiresInS: number } | null = null;
    try {
      fresh = (await this.opts.renew?.()) ?? null;
    } catch {
      fresh = null;
    }
    if (this.stopped || this.ws !== ws || !ws) return;
    if (fresh === null) {
      // Retry within what is left; if the login ended, the gateway closes (4410) anyway.
      this.scheduleRenew(Math.max(2, ttlS / 2));
      return;
    }
    if (ws.readyState === OPEN) ws.send(JSON.stringify({ type: 'renew', ticket: fresh.ticket }));
    this.scheduleRenew(fresh.expiresInS);
  }

  private scheduleReconnect(message: string): void {
    this.update({ connection: 'closed', connectionMessage: message });
    if (this.stopped || this.opts.reconnect === false) return;
    const delay = this.backoffMs;
    this.backoffMs = Math.min(this.backoffMs * 2, this.opts.maxBackoffMs ?? 5000);
    this.timer = setTimeout(() => {
      this.timer = null;
      void this.open();
    }, delay);
  }

  // --------------------------------------------------------------- sending
  /** Send a command; false when not connected (nothing is queued: commands are live). */
  send(cmd: ClientCommand): boolean {
    const ws = this.ws;
    if (!ws || ws.readyState !== OPEN || this.snap.connection !== 'open') return false;
    ws.send(JSON.stringify(cmd));
    return true;
  }

  /** E-stop: sent even before `hello` if the socket is open at all. */
  estop(source: 'button' | 'keyboard' | 'gamepad'): boolean {
    const ws = this.ws;
    if (!ws || ws.readyState !== OPEN) return false;
    ws.send(JSON.stringify({ type: 'estop', source }));
    return true;
  }

  clearError(): void {
    if (this.snap.error) this.update({ error: null });
  }

  // -------------------------------------------------------------- receiving
  /** Handle one text frame (public for tests). */
  handleText(text: string): void {
    const msg = parseServerMessage(text);
    if (msg) this.handle(msg);
  }

  handle(msg: ServerMessage): void {
    switch (msg.type) {
      case 'samples':
        if (this.lastSeq >= 0 && msg.seq !== this.lastSeq + 1) this.seqGaps++;
        this.lastSeq = msg.seq;
        this.ring.push(msg);
        this.batches++;
        return;
      case 'hello':
        if (msg.schema_version !== SCHEMA_VERSION) {
          this.update({
            connection: 'incompatible',
            connectionMessage: `The rig speaks protocol version ${msg.schema_version}; this page knows ${SCHEMA_VERSION}. Reload the page after an update.`,
            hello: msg,
          });
          const ws = this.ws;
          this.ws = null;
          ws?.close(1000, 'unsupported schema version');
          this.stopped = true;
          return;
        }
        this.ring.clear();
        this.update({ connection: 'open', connectionMessage: null, refusedOrigin: null, hello: msg });
        if (msg.auth === 'token') this.scheduleRenew(this.ticketTtlS ?? 60);
        return;
      case 'state':
        this.update({
          state: msg,
          fault: msg.fault,
          faults: msg.faults ?? (msg.fault ? [msg.fault] : []),
          stateSeq: this.snap.stateSeq + 1,
        });
        return;
      case 'fault': {
        const info: FaultInfo = { reason: msg.reason, code: msg.code, t: msg.t, detail: msg.detail ?? null };
        // A fault reported while another is latched is added, never shown as the cause.
        if (msg.while_latched && this.snap.fault) this.update({ faults: [...this.snap.faults, info] });
        else this.update({ fault: info, faults: [info] });
        return;
      }
      case 'error':
        // An origin refusal is not a rejected command: the 4403 close that follows tells it.
        if (msg.field === 'origin' && this.snap.connection !== 'open') return;
        this.update({ error: msg });
        return;
      case 'event':
        this.handleEvent(msg);
        return;
      case 'reference':
        this.preview = new ReferencePreview(msg.t0, msg.dt, msg.theta_upper, msg.theta_lower);
        return;
      case 'rom_check': {
        // A check that ended answers a refusal of its capture (e.g. under 5°): that error is old news.
        const stale = msg.status !== 'running' && this.snap.error?.command?.startsWith('rom_check');
        this.update(stale ? { romCheck: msg, error: null } : { romCheck: msg });
        return;
      }
      case 'difficulty':
        this.update({ difficulty: msg });
        return;
      case 'pong':
        return;
    }
  }

  private handleEvent(e: EventMessage): void {
    const patch: Partial<LiveSnapshot> = { lastEvent: e };
    switch (e.event) {
      case 'score':
        if (typeof e.score === 'number') {
          patch.score = {
            score: e.score,
            passed: e.passed ?? e.score >= 60,
            phaseIndex: e.phase_index ?? null,
            taskIndex: e.task_index ?? null,
            attempt: e.attempt ?? null,
            retry: false,
            t: e.t,
            practice: this.snap.state?.protocol.step === 'practice',
          };
        }
        break;
      case 'retry': {
        const prev = this.snap.score;
        patch.score = {
          score: e.score ?? prev?.score ?? 0,
          passed: false,
          phaseIndex: e.phase_index ?? prev?.phaseIndex ?? null,
          taskIndex: e.task_index ?? prev?.taskIndex ?? null,
          attempt: e.attempt ?? prev?.attempt ?? null,
          retry: true,
          t: e.t,
          practice: false,
        };
        break;
      }
      case 'task_start':
        patch.score = null;
        patch.notice = null;
        break;
      case 'protocol_start':
        patch.score = null;
        patch.notice = null;
        patch.difficulty = null;
        this.preview = null;
        break;
      case 'task_end':
        // The preview belongs to the task that just ended.
        this.preview = null;
        break;
      case 'align':
        patch.notice = e.message ?? null;
        break;
      case 'reset':
        if (e.message === 'accepted') {
          patch.fault = null;
          patch.faults = [];
        }
        break;
    }
    this.update(patch);
    for (const l of this.eventListeners) l(e);
  }
}

function withoutQuery(url: string): string {
  try {
    const u = new URL(url);
    u.search = '';
    return u.toString();
  } catch {
    return url.split('?')[0] ?? url;
  }
}

/** The origin named in a 4403 close reason ("origin not allowed: X"), else this page's own. */
export function refusedOriginOf(reason: string): string {
  const m = /^origin not allowed: (.+)$/.exec(reason);
  if (m?.[1]) return m[1];
  return globalThis.location?.origin ?? 'this page';
}
