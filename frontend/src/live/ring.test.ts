import { describe, expect, it } from 'vitest';

import { SampleRing } from './ring';

function batch(t0: number, n: number, ref: boolean) {
  const t = Array.from({ length: n }, (_, i) => t0 + i * 0.001);
  const v = t.map((x) => x * 10);
  const r = ref ? v.map((x) => x + 1) : v.map(() => null);
  return { t, theta_1: v, theta_2: v.map((x) => -x), theta_ref: r, theta_upper: r, theta_lower: r, dropped: 0 };
}

describe('SampleRing', () => {
  it('preallocates typed arrays and keeps samples in order', () => {
    const ring = new SampleRing(100);
    expect(ring.t).toBeInstanceOf(Float64Array);
    expect(ring.ch.theta_1).toBeInstanceOf(Float32Array);
    ring.push(batch(1, 20, true));
    expect(ring.length).toBe(20);
    expect(ring.timeAt(0)).toBeCloseTo(1);
    expect(ring.lastTime).toBeCloseTo(1.019);
    expect(ring.last('theta_2')).toBeCloseTo(-10.19, 4);
  });

  it('maps null to NaN (no reference loaded)', () => {
    const ring = new SampleRing(10);
    ring.push(batch(0, 3, false));
    expect(Number.isNaN(ring.last('theta_upper'))).toBe(true);
    expect(ring.last('theta_1')).toBeCloseTo(0.02, 5);
  });

  it('wraps around, dropping the oldest, without reallocating', () => {
    const ring = new SampleRing(50);
    const buffer = ring.t.buffer;
    for (let k = 0; k < 10; k++) ring.push(batch(k * 0.02, 20, true));
    expect(ring.total).toBe(200);
    expect(ring.length).toBe(50);
    expect(ring.start).toBe(150);
    expect(ring.timeAt(ring.start)).toBeCloseTo(0.15, 6);
    expect(ring.lastTime).toBeCloseTo(0.199, 6);
    expect(ring.t.buffer).toBe(buffer);
  });

  it('keeps only the newest part of a batch larger than the ring', () => {
    const ring = new SampleRing(10);
    ring.push(batch(0, 25, true));
    expect(ring.length).toBe(10);
    expect(ring.timeAt(ring.start)).toBeCloseTo(0.015, 6);
    expect(ring.lastTime).toBeCloseTo(0.024, 6);
  });

  it('finds the first sample at or after a time (binary search over the wrap)', () => {
    const ring = new SampleRing(64);
    for (let k = 0; k < 7; k++) ring.push(batch(k * 0.02, 20, true));
    const i = ring.lowerBound(0.1305);
    expect(ring.timeAt(i)).toBeGreaterThanOrEqual(0.1305);
    expect(ring.timeAt(i - 1)).toBeLessThan(0.1305);
    expect(ring.lowerBound(-1)).toBe(ring.start);
    expect(ring.lowerBound(99)).toBe(ring.total);
  });

  it('counts dropped samples and clears', () => {
    const ring = new SampleRing(10);
    ring.push({ ...batch(0, 2, true), dropped: 40 });
    expect(ring.dropped).toBe(40);
    ring.clear();
    expect(ring.length).toBe(0);
    expect(Number.isNaN(ring.lastTime)).toBe(true);
  });
});
