/**
 * Interactive simulator input (SPEC §9): the browser drives the simulated
 * active limb with `limb_input`.
 *
 * - pointer drag (or wheel) on the canvas → `position_deg` (the angle under
 *   the pointer / the wheel target);
 * - ArrowUp / ArrowDown held, or a gamepad stick → `velocity_dps`.
 *
 * Sent at a modest fixed rate (default 50 Hz) only while input is active; a
 * held key is re-sent so the gateway's velocity timeout (0.3 s) never stops a
 * deliberate move, and releasing sends one final zero.
 */
import type { LiveClient } from './client';
import type { ClientCommand } from './protocol';

export interface InputOptions {
  rateHz?: number;
  keySpeedDps?: number;
  gamepadSpeedDps?: number;
  /** Maps a pointer's client y to degrees (the renderer's axis). */
  yToDegrees: (clientY: number) => number;
  /** Current angle of the active limb (°), for the wheel's starting point. */
  currentAngle: () => number;
}

const DEADZONE = 0.15;

export function clampDeg(v: number): number {
  return Math.max(-360, Math.min(360, v));
}

/** Velocity for the held arrow keys (up positive). */
export function keysToVelocity(up: boolean, down: boolean, speed: number): number {
  return (up ? speed : 0) - (down ? speed : 0);
}

/** Velocity from a stick axis in [-1, 1] (pushed up is negative on gamepads). */
export function axisToVelocity(axis: number, speed: number): number {
  if (!Number.isFinite(axis) || Math.abs(axis) < DEADZONE) return 0;
  const s = (Math.abs(axis) - DEADZONE) / (1 - DEADZONE);
  return -Math.sign(axis) * s * speed;
}

export class InputDriver {
  private readonly client: LiveClient;
  private readonly canvas: HTMLElement;
  private readonly opts: Required<Omit<InputOptions, 'yToDegrees' | 'currentAngle'>> &
    Pick<InputOptions, 'yToDegrees' | 'currentAngle'>;
  private timer: ReturnType<typeof setInterval> | null = null;
  private up = false;
  private down = false;
  private dragging = false;
  private pointerDeg: number | null = null;
  private wheelDeg: number | null = null;
  private wheelUntil = 0;
  private wasActive = false;
  private enabled = false;
  /** limb_input messages sent (tests read it). */
  sent = 0;
  lastCommand: ClientCommand | null = null;

  constructor(client: LiveClient, canvas: HTMLElement, opts: InputOptions) {
    this.client = client;
    this.canvas = canvas;
    this.opts = { rateHz: 50, keySpeedDps: 20, gamepadSpeedDps: 30, ...opts };
  }

  setEnabled(on: boolean): void {
    if (on === this.enabled) return;
    this.enabled = on;
    if (on) {
      this.canvas.addEventListener('pointerdown', this.onPointerDown);
      this.canvas.addEventListener('pointermove', this.onPointerMove);
      this.canvas.addEventListener('pointerup', this.onPointerUp);
      this.canvas.addEventListener('pointercancel', this.onPointerUp);
      this.canvas.addEventListener('wheel', this.onWheel, { passive: false });
      window.addEventListener('keydown', this.onKeyDown);
      window.addEventListener('keyup', this.onKeyUp);
      window.addEventListener('blur', this.onBlur);
      this.timer = setInterval(this.tick, 1000 / this.opts.rateHz);
    } else {
      this.canvas.removeEventListener('pointerdown', this.onPointerDown);
      this.canvas.removeEventListener('pointermove', this.onPointerMove);
      this.canvas.removeEventListener('pointerup', this.onPointerUp);
      this.canvas.removeEventListener('pointercancel', this.onPointerUp);
      this.canvas.removeEventListener('wheel', this.onWheel);
      window.removeEventListener('keydown', this.onKeyDown);
      window.removeEventListener('keyup', this.onKeyUp);
      window.removeEventListener('blur', this.onBlur);
      if (this.timer !== null) clearInterval(this.timer);
      this.timer = null;
      if (this.wasActive) this.emit({ type: 'limb_input', velocity_dps: 0 });
      this.reset();
    }
  }

  dispose(): void {
    this.setEnabled(false);
  }

  private reset(): void {
    this.up = this.down = this.dragging = false;
    this.pointerDeg = this.wheelDeg = null;
    this.wasActive = false;
  }

  private emit(cmd: ClientCommand): void {
    if (this.client.send(cmd)) {
      this.sent++;
      this.lastCommand = cmd;
    }
  }

  private onPointerDown = (e: PointerEvent): void => {
    this.dragging = true;
    this.pointerDeg = this.opts.yToDegrees(e.clientY);
    try {
      this.canvas.setPointerCapture(e.pointerId);
    } catch {
      /* not capturable (synthetic events) */
    }
  };

  private onPointerMove = (e: PointerEvent): void => {
    if (this.dragging) this.pointerDeg = this.opts.yToDegrees(e.clientY);
  };

  private onPointerUp = (): void => {
    this.dragging = false;
    this.pointerDeg = null;
  };

  private onWheel = (e: WheelEvent): void => {
    e.preventDefault();
    const base = this.wheelDeg ?? this.opts.currentAngle();
    const start = Number.isFinite(base) ? base : 0;
    // One notch (≈100 px) ≈ 2°; wheel up raises the limb.
    this.wheelDeg = clampDeg(start - (e.deltaY / 100) * 2);
    this.wheelUntil = performance.now() + 1500;
  };

  private onKeyDown = (e: KeyboardEvent): void => {
    if (e.key === 'ArrowUp') this.up = true;
    else if (e.key === 'ArrowDown') this.down = true;
    else return;
    e.preventDefault();
  };

  private onKeyUp = (e: KeyboardEvent): void => {
    if (e.key === 'ArrowUp') this.up = false;
    else if (e.key === 'ArrowDown') this.down = false;
  };

  private onBlur = (): void => {
    this.up = this.down = this.dragging = false;
  };

  private gamepadVelocity(): number {
    if (typeof navigator === 'undefined' || typeof navigator.getGamepads !== 'function') return 0;
    let v = 0;
    for (const pad of navigator.getGamepads()) {
      if (!pad) continue;
      const axis = pad.axes[1] ?? 0;
      v = axisToVelocity(axis, this.opts.gamepadSpeedDps);
      if (v !== 0) break;
    }
    return v;
  }

  /** One input period: send what is active (public for tests). */
  tick = (): void => {
    let cmd: ClientCommand | null = null;
    if (this.dragging && this.pointerDeg !== null) {
      cmd = { type: 'limb_input', position_deg: clampDeg(this.pointerDeg) };
    } else if (this.up || this.down) {
      cmd = { type: 'limb_input', velocity_dps: keysToVelocity(this.up, this.down, this.opts.keySpeedDps) };
    } else if (this.wheelDeg !== null && performance.now() < this.wheelUntil) {
      cmd = { type: 'limb_input', position_deg: this.wheelDeg };
    } else {
      this.wheelDeg = null;
      const v = this.gamepadVelocity();
      if (v !== 0) cmd = { type: 'limb_input', velocity_dps: v };
    }
    if (cmd) {
      this.emit(cmd);
      this.wasActive = true;
    } else if (this.wasActive) {
      // Input released: one explicit stop, then silence.
      this.emit({ type: 'limb_input', velocity_dps: 0 });
      this.wasActive = false;
    }
  };
}

/**
 * E-stop from a gamepad: the east face button (B / ○, standard mapping index
 * 1) pressed sends `estop` with source "gamepad". Polled at 20 Hz only while
 * a gamepad is connected.
 */
export class GamepadStop {
  private timer: ReturnType<typeof setInterval> | null = null;
  private wasDown = false;
  private readonly onStop: () => void;

  constructor(onStop: () => void) {
    this.onStop = onStop;
    window.addEventListener('gamepadconnected', this.onConnect);
    window.addEventListener('gamepaddisconnected', this.onDisconnect);
  }

  private onConnect = (): void => {
    if (this.timer === null) this.timer = setInterval(this.poll, 50);
  };

  private onDisconnect = (): void => {
    const any = typeof navigator.getGamepads === 'function' && navigator.getGamepads().some((p) => p);
    if (!any && this.timer !== null) {
      clearInterval(this.timer);
      this.timer = null;
    }
  };

  private poll = (): void => {
    if (typeof navigator.getGamepads !== 'function') return;
    const down = navigator.getGamepads().some((pad) => Boolean(pad?.buttons[1]?.pressed));
    if (down && !this.wasDown) this.onStop();
    this.wasDown = down;
  };

  dispose(): void {
    window.removeEventListener('gamepadconnected', this.onConnect);
    window.removeEventListener('gamepaddisconnected', this.onDisconnect);
    if (this.timer !== null) clearInterval(this.timer);
    this.timer = null;
  }
}
