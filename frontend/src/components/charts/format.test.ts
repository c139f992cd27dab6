import { describe, expect, it } from 'vitest';

import { fmt, fmtP, fmtSigned } from './format';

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
