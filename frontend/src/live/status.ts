/** Words for the slow chrome, from the state message (pure, unit-tested). */
import type { Direction, FaultInfo, ProtocolStatus, RigLifecycle, StateMessage } from './protocol';

/** The subject's active limb per the control direction: left-to-right → 1 (left handle). */
export function activeTerminal(direction: Direction | null | undefined): 1 | 2 {
  return direction === 'right-to-left' ? 2 : 1;
}

export function progressText(p: ProtocolStatus | undefined | null): string | null {
  if (!p || p.status === 'idle' || p.task_count === 0 || p.task_index === null) return null;
  // A practice run is not one of the counted tasks: naming it "Task 1 of 2"
  // beside the "Practice run" card contradicted the screen (issue 13).
  const parts = [p.step === 'practice' ? 'Practice run' : `Task ${p.task_index + 1} of ${p.task_count}`];
  if (p.phase_count > 1 && p.phase_index !== null) parts.push(`phase ${p.phase_index + 1} of ${p.phase_count}`);
  if (p.attempt > 1) parts.push(`attempt ${p.attempt}`);
  return parts.join(' · ');
}

export type Screen = 'offline' | 'idle' | 'countdown' | 'practice' | 'task' | 'rest' | 'paused' | 'waiting' | 'done' | 'fault';

export function screenFor(state: StateMessage | null, connected: boolean): Screen {
  if (!connected || !state) return 'offline';
  if (state.fault) return 'fault';
  const p = state.protocol;
  if (p.status === 'paused') return 'paused';
  // Fault reset, protocol held until the therapist resumes: the step and its
  // countdown are the interrupted one's, frozen, so showing them would say
  // "Practice run 11 s left" while nothing runs (issue 13).
  if (p.status === 'faulted') return 'waiting';
  if (p.status === 'running') {
    switch (p.step) {
      case 'countdown':
        return 'countdown';
      case 'practice':
        return 'practice';
      case 'task':
        return 'task';
      case 'rest':
      case 'phase_rest':
        return 'rest';
      default:
        return 'countdown';
    }
  }
  if (p.status === 'finished') return 'done';
  return 'idle';
}

/**
 * A protocol is loaded on the rig (running, paused, or held after a fault): the
 * view must not offer to start another one (the gateway would refuse it).
 */
export function protocolLoaded(p: ProtocolStatus | undefined | null): boolean {
  return p?.status === 'running' || p?.status === 'paused' || p?.status === 'faulted';
}

/** The toggle's two choices; 'me' is the browser's `limb_input`. */
export type DriverChoice = 'virtual' | 'me';

/** A click on the toggle: the choice sent, and the gateway clock (last state's t) then. */
export interface DriverRequest {
  choice: DriverChoice;
  t: number;
}

/**
 * Gateway seconds a click shows before the state confirms it. The gateway sends
 * the state at once after a `set_driver`, so this only bridges the round trip;
 * a refused or overtaken request falls back to the rig's driver after it.
 */
export const DRIVER_CONFIRM_S = 1.0;

/**
 * Which driver the toggle shows: the gateway's (`state.driver`), because the rig
 * keeps one driver for every tab — a newly opened tab shows what the rig does,
 * not a default. A click shows its choice until the state confirms it (or for
 * DRIVER_CONFIRM_S of gateway time). An older gateway that does not report the
 * driver leaves the page's own last choice.
 */
export function shownDriver(state: StateMessage | null, request: DriverRequest | null): DriverChoice {
  const reported = state?.driver;
  if (state === null || reported === undefined || reported === null) return request?.choice ?? 'virtual';
  const truth: DriverChoice = reported === 'browser' ? 'me' : 'virtual';
  if (request !== null && truth !== request.choice && state.t < request.t + DRIVER_CONFIRM_S) return request.choice;
  return truth;
}

/** A short-lived note ("Stop sent to the rig.") and the screen it was said on. */
export interface TransientNote {
  text: string;
  screen: Screen;
}

/**
 * The note while the screen it answered is still showing; once the screen moves
 * on (fault latched, reset, next step) it is old news and is not shown again.
 */
export function visibleNote(note: TransientNote | null, screen: Screen): string | null {
  return note !== null && note.screen === screen ? note.text : null;
}

/** Whole seconds for a countdown display (3, 2, 1 …), never negative. */
export function wholeSeconds(s: number | null): number | null {
  if (s === null || !Number.isFinite(s)) return null;
  return Math.max(0, Math.ceil(s - 1e-6));
}

export function mmss(s: number | null): string {
  const n = wholeSeconds(s);
  if (n === null) return '';
  const m = Math.floor(n / 60);
  const r = n % 60;
  return m > 0 ? `${m}:${String(r).padStart(2, '0')}` : `${r} s`;
}

/**
 * Calm plain words for the person training: what happened and what to do, no
 * codes, numbers or jargon (the therapist sees those on the console). Null when
 * nothing is wrong. `rigState` is the live one (undefined while offline).
 */
export function patientFaultText(fault: FaultInfo | null, rigState: RigLifecycle | undefined): string | null {
  if (rigState === 'disconnected') {
    return 'The machine has lost its connection and has stopped. The handles are free. Please rest your arms; your therapist will sort it out.';
  }
  if (!fault) return null;
  if (fault.code === 'estop') {
    return 'Stopped, as asked. The handles are free. Please rest your arms; your therapist will carry on with you.';
  }
  return 'The rig stopped to keep you safe. The handles are free. Please rest your arms; your therapist will restart it.';
}

/**
 * The therapist's technical lines for every fault since the last reset: the
 * latched one (the cause) first, then each reported while it stayed latched.
 */
export function faultDetailLines(faults: FaultInfo[]): string[] {
  return faults.map((f, i) => {
    const detail = f.detail ? ` (${f.detail})` : '';
    const when = Number.isFinite(f.t) ? ` at t = ${f.t.toFixed(3)} s` : '';
    return `${i === 0 ? '' : 'then: '}${f.reason} [${f.code}]${detail}${when}`;
  });
}
