/**
 * One place for the words Duet shows people: a plain label first, the paper's
 * symbol second, a short explanation, and where the definition comes from.
 * Pages label metrics with <Term id="…"> (hover or focus shows the
 * explanation) and the glossary page lists every entry, so a heading never
 * has to cite "[KIM] Eq. 15" itself. The metrics' words come from the metric
 * catalogue (metricCatalogue.gen.ts, generated from training/catalogue.py).
 */
import { METRIC_CATALOGUE, type MetricKey } from './metricCatalogue.gen';

export interface GlossaryEntry {
  /** Plain words, shown first. */
  label: string;
  /** The paper's symbol, shown after the label; omitted when there is none. */
  symbol?: string;
  /** Unit as shown at the edge (degrees, not radians). */
  unit?: string;
  /** One or two sentences a therapist can read aloud. */
  explanation: string;
  /** Where the definition comes from (SPEC.md and the seed papers). */
  source?: string;
}

/** The metrics' entries come from the metric catalogue (training/catalogue.py, generated). */
const METRIC_TERMS = Object.fromEntries(
  Object.values(METRIC_CATALOGUE).map((m): [MetricKey, GlossaryEntry] => [
    m.key,
    {
      label: m.label,
      ...(m.symbol ? { symbol: m.symbol } : {}),
      ...(m.displayUnit ? { unit: m.displayUnit } : {}),
      explanation: m.explanation,
      source: m.source,
    },
  ]),
) as Record<MetricKey, GlossaryEntry>;

export const GLOSSARY = {
  ...METRIC_TERMS,
  relative_improvement_pct: {
    label: 'Relative improvement',
    symbol: 'I',
    unit: '%',
    explanation:
      'The change of the fitted trend line from the first to the last session, as a percentage of the first. For error measures a negative value is an improvement.',
    source: '[KIM] Eq. 15',
  },
  trend_fit: {
    label: 'Trend across sessions',
    explanation:
      'A straight line fitted to one value per session, to show the direction of change without the day-to-day noise.',
    source: '[KIM] Eq. 15',
  },
  phase_effect: {
    label: 'First vs last task of a phase',
    explanation: 'The change from the first to the last task inside one training phase (last minus first).',
    source: '[LI] Table VI',
  },
  pre_post: {
    label: 'Before and after training',
    explanation: 'Each clinical assessment taken before training beside the same assessment taken after.',
    source: '[KIM] Table III',
  },
  fugl_meyer: {
    label: 'Fugl-Meyer upper extremity',
    symbol: 'FM-UE',
    unit: 'points, 0–66',
    explanation: 'A clinical motor-function score of the arm, scored by a therapist; higher is better.',
  },
  hotelling: {
    label: 'Combined test of the three error measures',
    symbol: 'Hotelling T²',
    explanation:
      'One test on mean band error, band error spread and speed error together; the p-value is the chance of a difference this large if training changed nothing.',
    source: 'SPEC §7',
  },
  p_value: {
    label: 'p-value',
    symbol: 'p',
    explanation: 'Below 0.05 is usually read as a difference unlikely to be chance alone.',
  },
  band_width_deg: {
    label: 'Band width',
    symbol: 'd',
    unit: '°',
    explanation: 'The width of the target band the handle should stay in.',
    source: 'SPEC §5',
  },
  overruns: {
    label: 'Late control cycles',
    explanation:
      'Control cycles (1 kHz) that finished after their deadline since the gateway started. A few are harmless; a growing number means the computer is overloaded.',
  },
} as const satisfies Record<string, GlossaryEntry>;

export type GlossaryId = keyof typeof GLOSSARY;

/** "Mean band error (θ̄)": words first, the paper's symbol second. */
export function termLabel(id: GlossaryId, { withUnit = false }: { withUnit?: boolean } = {}): string {
  const entry: GlossaryEntry = GLOSSARY[id];
  const symbol = entry.symbol ? ` (${entry.symbol})` : '';
  const unit = withUnit && entry.unit ? `, ${entry.unit}` : '';
  return `${entry.label}${symbol}${unit}`;
}
