/** Number formatting for tables: null, NaN and infinities are shown as an em dash, never "NaN". */
export function fmt(value: number | null | undefined, digits = 2): string {
  if (value === null || value === undefined || !Number.isFinite(value)) return '—';
  return value.toFixed(digits);
}

export function fmtSigned(value: number | null | undefined, digits = 2): string {
  if (value === null || value === undefined || !Number.isFinite(value)) return '—';
  return (value > 0 ? '+' : value < 0 ? '−' : '') + Math.abs(value).toFixed(digits);
}

export function fmtP(p: number | null | undefined): string {
  if (p === null || p === undefined || !Number.isFinite(p)) return '—';
  return p < 0.0001 ? '< 0.0001' : p.toFixed(4);
}

export function fmtDate(iso: string | null | undefined): string {
  if (!iso) return '—';
  const d = new Date(iso);
  return Number.isNaN(d.getTime()) ? iso : d.toLocaleDateString(undefined, { dateStyle: 'medium' });
}

export function fmtDateTime(iso: string | null | undefined): string {
  if (!iso) return '—';
  const d = new Date(iso);
  return Number.isNaN(d.getTime()) ? iso : d.toLocaleString(undefined, { dateStyle: 'medium', timeStyle: 'short' });
}

/** A chart legend's value: two decimals at most, a dash for no value (never "--" or 63.26666). */
export function legendValue(v: number | null | undefined): string {
  if (v == null || !Number.isFinite(v)) return '—';
  return String(Number(v.toFixed(2)));
}

/** Series colours: Okabe–Ito, darkened for contrast on white; never the only carrier of meaning. */
export const COLOURS = ['#0a4f9e', '#b35900', '#007a5e', '#8e3a80', '#5f6b7a'];

/**
 * How a chart's y-axis should treat a metric: a score lives on its full 0–100
 * scale (a 2-point change must not fill the plot), a non-negative quantity
 * (an error, a range of motion) starts at 0, anything else gets padding.
 */
export type AxisKind = 'score' | 'fraction' | 'from-zero' | 'free';

export function axisKind(metricKey: string): AxisKind {
  if (metricKey === 'score') return 'score';
  if (metricKey === 'efficiency_index') return 'fraction';
  if (metricKey.endsWith('_deg') || metricKey.endsWith('_dps')) return 'from-zero';
  return 'free';
}

/** A round step ≥ span / 5 (1, 2 or 5 × 10^k). */
function niceStep(span: number): number {
  const raw = span / 5;
  const mag = 10 ** Math.floor(Math.log10(raw));
  const f = raw / mag;
  return (f <= 1 ? 1 : f <= 2 ? 2 : f <= 5 ? 5 : 10) * mag;
}

/**
 * The y range [min, max] for data between dataMin and dataMax (null when there
 * is no data). Score: 0–100, widened only if a value falls outside; fraction:
 * 0–1 likewise. From zero:
 * 0 to a round number above the largest value (negative data extends below 0).
 * Free: the data range padded to round numbers. Never an empty range.
 */
export function axisRange(dataMin: number | null | undefined, dataMax: number | null | undefined, kind: AxisKind): [number, number] {
  const finite = (v: number | null | undefined): v is number => v != null && Number.isFinite(v);
  if (kind === 'score') {
    const lo = finite(dataMin) ? Math.min(0, Math.floor(dataMin)) : 0;
    const hi = finite(dataMax) ? Math.max(100, Math.ceil(dataMax)) : 100;
    return [lo, hi];
  }
  if (kind === 'fraction') {
    // A 0–1 index (the efficiency index): its whole scale, widened only by values outside it.
    return [finite(dataMin) ? Math.min(0, dataMin) : 0, finite(dataMax) ? Math.max(1, dataMax) : 1];
  }
  if (!finite(dataMin) || !finite(dataMax)) return [0, 1];
  let lo = Math.min(dataMin, dataMax);
  let hi = Math.max(dataMin, dataMax);
  if (kind === 'from-zero') {
    lo = Math.min(0, lo);
    hi = Math.max(0, hi);
  }
  if (hi - lo < 1e-9) {
    const pad = Math.abs(hi) > 0 ? Math.abs(hi) * 0.5 : 1;
    hi += pad;
    if (kind === 'free') lo -= pad;
  }
  const step = niceStep((hi - lo) * 1.1);
  const outLo = kind === 'from-zero' && lo >= 0 ? 0 : Math.floor(lo / step) * step;
  const outHi = Math.ceil((hi + (hi - lo) * 0.05) / step) * step;
  return [outLo, outHi > hi ? outHi : outHi + step];
}
