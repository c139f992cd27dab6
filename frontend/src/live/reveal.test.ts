import { describe, expect, it } from 'vitest';

import { ReferencePreview, insideBand, timeToX, valueRange, viewWindow } from './reveal';

describe('viewWindow', () => {
  it('shows history to the left and reveals only up to now + look-ahead', () => {
    const w = viewWindow(20, { historyS: 8, lookAheadS: 1, marginS: 0.5 });
    expect(w.t0).toBe(12);
    expect(w.now).toBe(20);
    expect(w.revealUntil).toBe(21);
    expect(w.t1).toBe(21.5);
  });

  it('never reveals behind now (negative look-ahead clamps to 0)', () => {
    const w = viewWindow(5, { historyS: 4, lookAheadS: -3 });
    expect(w.revealUntil).toBe(5);
  });

  it('maps time to pixels linearly', () => {
    const w = viewWindow(10, { historyS: 10, lookAheadS: 0, marginS: 0 });
    expect(timeToX(0, w, 0, 1000)).toBe(0);
    expect(timeToX(5, w, 0, 1000)).toBe(500);
    expect(timeToX(10, w, 100, 1000)).toBe(1100);
  });
});

describe('ReferencePreview', () => {
  // A band known for a whole 10 s task from t0 = 100 s at 10 ms.
  const n = 1001;
  const up = Array.from({ length: n }, (_, i) => i * 0.01 + 2);
  const low = up.map((v) => v - 4);
  const pv = new ReferencePreview(100, 0.01, up, low);

  it('returns nothing after the reveal limit, even inside the window', () => {
    const [a, b] = pv.revealedRange(100, 110, 103.5);
    expect(a).toBe(0);
    expect(pv.t0 + (b - 1) * pv.dt).toBeCloseTo(103.5, 6);
    expect(pv.t0 + b * pv.dt).toBeGreaterThan(103.5);
  });

  it('starts at the window left edge', () => {
    const [a, b] = pv.revealedRange(105, 107, 108);
    expect(pv.t0 + a * pv.dt).toBeCloseTo(105, 6);
    expect(pv.t0 + (b - 1) * pv.dt).toBeCloseTo(107, 6);
  });

  it('is empty before the task and clamps after its end', () => {
    expect(pv.revealedRange(90, 99, 99.5)).toEqual([0, 0]);
    const [, b] = pv.revealedRange(108, 120, 130);
    expect(b).toBe(n);
    expect(pv.tEnd).toBeCloseTo(110, 6);
  });

  it('stores nulls as NaN', () => {
    const p = new ReferencePreview(0, 0.1, [1, null], [0, null]);
    expect(Number.isNaN(p.upper[1] as number)).toBe(true);
  });
});

describe('insideBand / valueRange', () => {
  it('classifies inside, outside and unknown', () => {
    expect(insideBand(10, 8, 12)).toBe(true);
    expect(insideBand(12, 8, 12)).toBe(true);
    expect(insideBand(12.01, 8, 12)).toBe(false);
    expect(insideBand(NaN, 8, 12)).toBeNull();
    expect(insideBand(10, NaN, NaN)).toBeNull();
  });

  it('pads, keeps a minimum span, and has a default', () => {
    expect(valueRange(0, 60)).toEqual([-5, 65]);
    const [lo, hi] = valueRange(10, 12);
    expect(hi - lo).toBe(30);
    expect(valueRange(Infinity, -Infinity)).toEqual([-5, 85]);
  });
});
