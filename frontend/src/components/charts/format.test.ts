import { describe, expect, it } from 'vitest';

import { axisKind, axisRange, fmt, fmtP, fmtSigned } from './format';

describe('number formatting', () => {
  it('never shows NaN or null as a number', () => {
    for (const bad of [null, undefined, Number.NaN, Number.POSITIVE_INFINITY]) {
      expect(fmt(bad)).toBe('—');
      expect(fmtSigned(bad)).toBe('—');
      expect(fmtP(bad)).toBe('—');
    }
  });
  it('signs differences and keeps small p-values readable', () => {
    expect(fmtSigned(2.5, 1)).toBe('+2.5');
    expect(fmtSigned(-0.25)).toBe('−0.25');
    expect(fmtP(0.1)).toBe('0.1000');
    expect(fmtP(1e-7)).toBe('< 0.0001');
  });
});

describe('axis ranges', () => {
  it('keeps a score on 0–100 so a 2-point change stays small', () => {
    expect(axisKind('score')).toBe('score');
    expect(axisRange(67.5, 70, 'score')).toEqual([0, 100]);
    expect(axisRange(null, null, 'score')).toEqual([0, 100]);
  });
  it('keeps the efficiency index on its 0–1 scale', () => {
    expect(axisKind('efficiency_index')).toBe('fraction');
    expect(axisRange(0.48, 0.52, 'fraction')).toEqual([0, 1]);
  });
  it('starts error measures and ranges of motion at zero, above the largest value', () => {
    expect(axisKind('theta_bar_deg')).toBe('from-zero');
    expect(axisKind('omega_sd_dps')).toBe('from-zero');
    const [lo, hi] = axisRange(1.2, 1.6, 'from-zero');
    expect(lo).toBe(0);
    expect(hi).toBeGreaterThan(1.6);
    expect(hi).toBeLessThanOrEqual(2.5);
  });
  it('never gives an empty range, and pads free axes on both sides', () => {
    expect(axisRange(0, 0, 'from-zero')).toEqual([0, expect.any(Number)]);
    expect(axisRange(0, 0, 'from-zero')[1]).toBeGreaterThan(0);
    const [lo, hi] = axisRange(-3, 5, 'free');
    expect(lo).toBeLessThanOrEqual(-3);
    expect(hi).toBeGreaterThan(5);
    const [a, b] = axisRange(4, 4, 'free');
    expect(a).toBeLessThan(4);
    expect(b).toBeGreaterThan(4);
    expect(axisRange(null, 3, 'from-zero')).toEqual([0, 1]);
  });
  it('extends below zero when an error-like value is negative', () => {
    expect(axisRange(-2, 3, 'from-zero')[0]).toBeLessThanOrEqual(-2);
  });
});
