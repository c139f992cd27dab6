/**
 * One place for the words Duet shows people: a plain label first, the paper's
 * symbol second, a short explanation, and where the definition comes from.
 * Pages label metrics with <Term id="…"> (hover or focus shows the
 * explanation) and the glossary page lists every entry, so a heading never
 * has to cite "[KIM] Eq. 15" itself.
 */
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

export const GLOSSARY = {
  score: {
    label: 'Score',
    unit: 'points, 0–100',
    explanation:
      'How closely the handle followed the moving target: 100 is perfect tracking, 60 is a pass. It falls as the average distance from the target grows.',
    source: '[LI] Eq. 22, [LI13] Eq. 1',
  },
  theta_bar_deg: {
    label: 'Mean band error',
    symbol: 'θ̄',
    unit: '°',
    explanation:
      'On average, how far the handle was outside the target band. 0 means it stayed inside the band the whole task.',
    source: '[LI] Eq. 23',
  },
  theta_sd_deg: {
    label: 'Band error spread',
    symbol: 'θ_SD',
    unit: '°',
    explanation:
      'The root-mean-square of the distance outside the band: large when the handle left the band far or often.',
    source: '[LI] Eq. 24 (the paper calls it SD; it is an RMS)',
  },
  omega_sd_dps: {
    label: 'Speed error',
    symbol: 'ω_SD',
    unit: '°/s',
    explanation: 'The root-mean-square difference between the target speed and the handle speed.',
    source: '[LI] Eq. 25',
  },
  theta_rms_deg: {
    label: 'Tracking error',
    symbol: 'θ_rms',
    unit: '°',
    explanation: 'The root-mean-square distance between the target and the handle; the score is computed from it.',
    source: '[LI] Eq. 22',
  },
  rom_deg: {
    label: 'Range of motion used',
    symbol: 'ROM',
    unit: '°',
    explanation: 'The largest minus the smallest handle angle reached during the task.',
    source: '[KIM] Eq. 5',
  },
  travel_deg: {
    label: 'Travel distance',
    unit: '°',
    explanation: 'How far the handle moved in total during the task, adding up every back-and-forth movement.',
    source: '[KIM] Eq. 6',
  },
  efficiency_index: {
    label: 'Efficiency index',
    symbol: 'EI',
    explanation:
      'From 0 to 1: high when both handles move together, close to the target and while actually moving; it falls with a gap between the hands, a large tracking error, or pauses.',
    source: '[KIM] Eq. 10–12',
  },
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
