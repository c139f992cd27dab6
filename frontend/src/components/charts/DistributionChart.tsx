import { useMemo } from 'react';
import type uPlot from 'uplot';

import { axisRange, COLOURS, type AxisKind } from './format';
import { UPlotChart } from './UPlotChart';

/**
 * Two groups' distributions as strip plots: x = group (1 = A, 2 = B, a small
 * deterministic jitter so ties stay visible), y = each subject's value. The
 * y-axis always includes 0 for an improvement (no change) and the natural
 * range of the metric otherwise (kind).
 */
export function DistributionChart({ a, b, label, kind = 'free' }: { a: number[]; b: number[]; label: string; kind?: AxisKind }) {
  const data = useMemo<uPlot.AlignedData>(() => {
    const points: Array<[number, number | null, number | null]> = [];
    a.forEach((v, i) => points.push([1 + jitter(i), v, null]));
    b.forEach((v, i) => points.push([2 + jitter(i), null, v]));
    points.sort((p, q) => p[0] - q[0]);
    return [points.map((p) => p[0]), points.map((p) => p[1]), points.map((p) => p[2])];
  }, [a, b]);
  const options = useMemo<Omit<uPlot.Options, 'width' | 'height'>>(
    () => ({
      mode: 1,
      scales: {
        x: { time: false, range: [0.5, 2.5] },
        y: { range: (_u, lo, hi) => (kind === 'free' ? axisRange(Math.min(0, lo ?? 0), Math.max(0, hi ?? 0), 'free') : axisRange(lo, hi, kind)) },
      },
      axes: [
        { label: 'Group', splits: () => [1, 2], values: (_u, vals) => vals.map((v) => (v === 1 ? 'A' : v === 2 ? 'B' : '')) },
        { label, size: 60, labelSize: 22 },
      ],
      series: [
        { label: 'Group' },
        { label: 'A', stroke: COLOURS[0], width: 0, points: { show: true, size: 9, fill: COLOURS[0] } },
        { label: 'B', stroke: COLOURS[1], width: 0, points: { show: true, size: 9, fill: COLOURS[1] } },
      ],
      // The axis names the groups; a hover legend of jittered x values says nothing.
      legend: { show: false },
      cursor: { drag: { x: false, y: false } },
    }),
    [label, kind],
  );
  return <UPlotChart options={options} data={data} height={320} title="Each subject's value, by group" testId="distribution-chart" />;
}

function jitter(i: number): number {
  return ((i * 37) % 11) / 11 * 0.3 - 0.15;
}
