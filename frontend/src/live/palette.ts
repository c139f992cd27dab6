/** Okabe–Ito colours (colour-blind safe); meaning never rests on colour alone. */
export const PALETTE = {
  background: '#ffffff',
  grid: '#d5dae1',
  axis: '#374151',
  text: '#111827',
  band: '#0072B2', // blue: the allowed band
  bandFill: 'rgba(0, 114, 178, 0.16)',
  terminal1: '#D55E00', // vermillion: left handle (terminal 1)
  terminal2: '#009E73', // bluish green: right handle (terminal 2)
  outside: '#E69F00', // orange: outside the band (with text + hollow marker)
  now: '#6b7280',
} as const;
