import { useMemo } from 'react';
import type uPlot from 'uplot';

import type { Difficulty, DifficultyHistory } from '../../api/generated/types.gen';
import { COLOURS, legendValue } from './format';
import { UPlotChart } from './UPlotChart';

/**
 * Adaptive difficulty beside the score (SPEC §8), as [MIAO] Fig. 8 draws
 * K_d⁻¹ + Δk per round: band width d (°) and speed v (°/s) on the left axis,
 * the score and the peak scale (as % of the protocol's peaks) on the right,
 * one point per adaptive task or per session.
 */
export interface DifficultySeries {
  /** x: 1, 2, … (task attempts in order, or session numbers). */
  x: number[];
  /** Tick labels for x ("S2·3": session 2, its 3rd adaptive task; or "Session 2"). */
  labels: string[];
  bandDeg: (number | null)[];
  speedDps: (number | null)[];
  scalePct: (number | null)[];
  score: (number | null)[];
}

function parts(d: Difficulty | null | undefined): [number | null, number | null, number | null] {
  if (!d) return [null, null, null];
  const pct = d.peak_scale == null ? null : d.peak_scale * 100;
  return [d.band_width_deg ?? null, d.speed_dps ?? null, pct];
}

/** Task by task: the difficulty each adaptive task ran at, and its score. */
export function taskSeries(history: DifficultyHistory, phaseName?: string): DifficultySeries {
  const tasks = history.tasks.filter((t) => phaseName === undefined || t.phase_name === phaseName);
  const perSession = new Map<number, number>();
  const out: DifficultySeries = { x: [], labels: [], bandDeg: [], speedDps: [], scalePct: [], score: [] };
  tasks.forEach((t, i) => {
    const nth = (perSession.get(t.session_number) ?? 0) + 1;
    perSession.set(t.session_number, nth);
    const [d, v, s] = parts(t.difficulty);
    out.x.push(i + 1);
    out.labels.push(`S${t.session_number}·${nth}`);
    out.bandDeg.push(d);
    out.speedDps.push(v);
    out.scalePct.push(s);
    out.score.push(t.score ?? null);
  });
  return out;
}

/**
 * Session by session: the difficulty each session reached (where the next one
 * starts, unless a therapist resets it) and its mean score. With several
 * adaptive phases, pass the phase's name (default: every phase, one point each).
 */
export function sessionSeries(history: DifficultyHistory, phaseName?: string): DifficultySeries {
  const rows = history.sessions.filter((s) => phaseName === undefined || s.phase_name === phaseName);
  const out: DifficultySeries = { x: [], labels: [], bandDeg: [], speedDps: [], scalePct: [], score: [] };
  rows.forEach((s) => {
    const [d, v, p] = parts(s.reached);
    out.x.push(s.session_number);
    out.labels.push(`Session ${s.session_number}`);
    out.bandDeg.push(d);
    out.speedDps.push(v);
    out.scalePct.push(p);
    out.score.push(s.mean_score ?? null);
  });
  return out;
}

/** The adaptive phases' names, in the order they first ran. */
export function phaseNames(history: DifficultyHistory): string[] {
  return [...new Set(history.tasks.map((t) => t.phase_name))];
}

export function DifficultyChart({ series, xLabel, title, testId }: { series: DifficultySeries; xLabel: string; title: string; testId: string }) {
  const data = useMemo<uPlot.AlignedData>(() => [series.x, series.bandDeg, series.speedDps, series.scalePct, series.score], [series]);
  const options = useMemo<Omit<uPlot.Options, 'width' | 'height'>>(() => {
    const labels = new Map(series.x.map((x, i) => [x, series.labels[i]]));
    const line = (label: string, colour: string | undefined, scale: string, dash?: number[]) => ({
      label,
      scale,
      value: (_u: uPlot, v: number | null) => legendValue(v),
      stroke: colour,
      width: 2,
      dash,
      points: { show: true, size: 7, fill: colour },
    });
    return {
      scales: {
        x: { time: false, range: (_u, lo, hi) => (lo === hi ? [lo - 1, hi + 1] : [lo - 0.5, hi + 0.5]) },
        difficulty: { range: (_u, _lo, hi) => [0, Math.max(Math.ceil((hi ?? 10) * 1.1), 10)] },
        percent: { range: [0, 120] },
      },
      axes: [
        { label: xLabel, values: (_u, vals) => vals.map((v) => labels.get(v) ?? '') },
        { label: 'Band d (°), speed v (°/s)', scale: 'difficulty', size: 56, labelSize: 22 },
        { label: 'Score, peak scale (%)', scale: 'percent', side: 1, size: 56, labelSize: 22, grid: { show: false } },
      ],
      series: [
        { label: xLabel, value: (_u, v) => labels.get(v) ?? '—' },
        line('Band width d (°)', COLOURS[0], 'difficulty'),
        line('Speed v (°/s)', COLOURS[1], 'difficulty'),
        line('Peak scale (%)', COLOURS[3], 'percent', [6, 4]),
        line('Score', COLOURS[2], 'percent', [2, 3]),
      ],
    };
  }, [series, xLabel]);
  return <UPlotChart options={options} data={data} height={300} title={title} testId={testId} />;
}
