/**
 * The dynamic display's time window (SPEC §5): the view shows the recent past
 * of both terminals and the band, and reveals the band only up to
 * now + look-ahead, so the next peak cannot be read in advance.
 *
 * Pure functions (no DOM) so the windowing is unit-tested.
 */

export interface ViewWindow {
  /** Left edge of the plot (s, gateway clock). */
  t0: number;
  /** Right edge of the plot (s). */
  t1: number;
  /** "Now": where the live traces end (s). */
  now: number;
  /** The band is drawn up to here and no further (s). */
  revealUntil: number;
}

export interface WindowOptions {
  /** Seconds of history to the left of "now". */
  historyS: number;
  /** Seconds of band revealed to the right of "now" (SPEC default 1 s). */
  lookAheadS: number;
  /** Extra empty margin right of the revealed band (s). */
  marginS?: number;
}

export const DEFAULT_LOOK_AHEAD_S = 1.0;

/** Window for the latest sample time `now`. */
export function viewWindow(now: number, opts: WindowOptions): ViewWindow {
  const look = Math.max(0, opts.lookAheadS);
  const margin = Math.max(0, opts.marginS ?? 0.25);
  return { t0: now - opts.historyS, t1: now + look + margin, now, revealUntil: now + look };
}

/** Pixel x of time t in a window drawn over [x0, x0 + width]. */
export function timeToX(t: number, w: ViewWindow, x0: number, width: number): number {
  return x0 + ((t - w.t0) / (w.t1 - w.t0)) * width;
}

/**
 * A whole task's band, known in advance (the proposed `reference` message);
 * the renderer only ever draws the part before `revealUntil`.
 */
export class ReferencePreview {
  readonly t0: number;
  readonly dt: number;
  readonly upper: Float32Array;
  readonly lower: Float32Array;

  constructor(t0: number, dt: number, upper: (number | null)[], lower: (number | null)[]) {
    if (!(dt > 0)) throw new Error('dt must be > 0');
    this.t0 = t0;
    this.dt = dt;
    const n = Math.min(upper.length, lower.length);
    this.upper = new Float32Array(n);
    this.lower = new Float32Array(n);
    for (let i = 0; i < n; i++) {
      this.upper[i] = upper[i] ?? NaN;
      this.lower[i] = lower[i] ?? NaN;
    }
  }

  get length(): number {
    return this.upper.length;
  }

  get tEnd(): number {
    return this.t0 + (this.length - 1) * this.dt;
  }

  /**
   * Index range [from, to) of the samples inside [tFrom, min(tTo, revealUntil)]:
   * nothing after revealUntil is ever returned.
   */
  revealedRange(tFrom: number, tTo: number, revealUntil: number): [number, number] {
    const end = Math.min(tTo, revealUntil);
    if (end < this.t0 || this.length === 0) return [0, 0];
    const from = Math.max(0, Math.floor((tFrom - this.t0) / this.dt));
    const to = Math.min(this.length, Math.floor((end - this.t0) / this.dt + 1e-9) + 1);
    return from < to ? [from, to] : [0, 0];
  }
}

/** Inside the band [lower, upper] (inclusive)? Unknown (NaN) → null. */
export function insideBand(theta: number, lower: number, upper: number): boolean | null {
  if (Number.isNaN(theta) || Number.isNaN(lower) || Number.isNaN(upper)) return null;
  return theta >= lower && theta <= upper;
}

/** Vertical axis range for the visible values, padded and never degenerate. */
export function valueRange(min: number, max: number, padDeg = 5, minSpanDeg = 30): [number, number] {
  if (!Number.isFinite(min) || !Number.isFinite(max)) return [-5, 85];
  let lo = min - padDeg;
  let hi = max + padDeg;
  if (hi - lo < minSpanDeg) {
    const mid = (lo + hi) / 2;
    lo = mid - minSpanDeg / 2;
    hi = mid + minSpanDeg / 2;
  }
  return [lo, hi];
}
