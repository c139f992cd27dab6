/**
 * Columnar ring buffer of live samples (uPlot habit: typed arrays, one per
 * channel). Preallocated once; pushing a batch never allocates. Nulls become
 * NaN, which the renderer reads as "no value here" (a gap in the line).
 *
 * Time is the gateway clock (s). Samples are kept in arrival order; the
 * gateway sends them consecutive and in order, so `t` is non-decreasing and
 * lookups by time are binary searches over the logical index.
 */
import type { Column, SamplesMessage } from './protocol';

export const CHANNELS = ['theta_1', 'theta_2', 'theta_ref', 'theta_upper', 'theta_lower'] as const;
export type Channel = (typeof CHANNELS)[number];

export class SampleRing {
  readonly capacity: number;
  readonly t: Float64Array;
  readonly ch: Record<Channel, Float32Array>;
  /** Samples ever pushed (logical index of the next one). */
  total = 0;
  /** Samples the gateway reported lost (slow client). */
  dropped = 0;

  constructor(capacity: number) {
    if (!Number.isInteger(capacity) || capacity < 2) throw new Error('capacity must be an integer ≥ 2');
    this.capacity = capacity;
    this.t = new Float64Array(capacity);
    this.ch = {
      theta_1: new Float32Array(capacity),
      theta_2: new Float32Array(capacity),
      theta_ref: new Float32Array(capacity),
      theta_upper: new Float32Array(capacity),
      theta_lower: new Float32Array(capacity),
    };
  }

  /** Number of samples currently held. */
  get length(): number {
    return Math.min(this.total, this.capacity);
  }

  /** Logical index of the oldest held sample. */
  get start(): number {
    return this.total - this.length;
  }

  clear(): void {
    this.total = 0;
    this.dropped = 0;
  }

  /** Append one samples batch (columnar, equal lengths). */
  push(batch: Pick<SamplesMessage, 't' | Channel> & { dropped?: number }): void {
    const n = batch.t.length;
    this.dropped += batch.dropped ?? 0;
    // A batch longer than the ring keeps only its newest samples.
    const from = n > this.capacity ? n - this.capacity : 0;
    if (from > 0) this.total += from;
    const cap = this.capacity;
    let slot = this.total % cap;
    const t = this.t;
    const cols: [Float32Array, Column][] = CHANNELS.map((name) => [this.ch[name], batch[name]]);
    for (let i = from; i < n; i++) {
      t[slot] = batch.t[i] as number;
      for (let c = 0; c < cols.length; c++) {
        const [dst, src] = cols[c] as [Float32Array, Column];
        const v = src[i];
        dst[slot] = v === null || v === undefined ? NaN : v;
      }
      slot = slot + 1 === cap ? 0 : slot + 1;
    }
    this.total += n - from;
  }

  /** Physical slot of logical index i (must be held). */
  slot(i: number): number {
    return i % this.capacity;
  }

  timeAt(i: number): number {
    return this.t[i % this.capacity] as number;
  }

  valueAt(channel: Channel, i: number): number {
    return this.ch[channel][i % this.capacity] as number;
  }

  /** Time of the newest sample, NaN when empty. */
  get lastTime(): number {
    return this.total === 0 ? NaN : this.timeAt(this.total - 1);
  }

  /** Newest value of a channel, NaN when empty. */
  last(channel: Channel): number {
    return this.total === 0 ? NaN : this.valueAt(channel, this.total - 1);
  }

  /** First logical index whose time is ≥ t (this.total if none). */
  lowerBound(time: number): number {
    let lo = this.start;
    let hi = this.total;
    while (lo < hi) {
      const mid = (lo + hi) >>> 1;
      if (this.timeAt(mid) < time) lo = mid + 1;
      else hi = mid;
    }
    return lo;
  }
}
