import { useMemo } from 'react';
import type uPlot from 'uplot';

import type { MetricInfo, ProgressSession, Trend } from '../../api/client';
import { COLOURS } from './format';
import { UPlotChart } from './UPlotChart';

/** One metric across sessions: the session scalars (points) and the first-order fit (line). */
export function MetricTrendChart({ metric, sessions, trend }: { metric: MetricInfo; sessions: ProgressSession[]; trend?: Trend }) {
  const data = useMemo<uPlot.AlignedData>(() => {
    const xs = sessions.map((s) => s.session_number);
    const ys = sessions.map((s) => s.values[metric.key] ?? null);
    const fit = xs.map((x) =>
      trend && trend.slope != null && trend.intercept != null ? trend.intercept + trend.slope * x : null,
    );
    return [xs, ys, fit];
  }, [sessions, metric.key, trend]);

  const options = useMemo<Omit<uPlot.Options, 'width' | 'height'>>(
    () => ({
      scales: { x: { time: false } },
      axes: [
        { label: 'Session', incrs: [1, 2, 5, 10], values: (_u, vals) => vals.map((v) => String(v)) },
        { label: metric.unit ? `${metric.label} (${metric.unit})` : metric.label, size: 60 },
      ],
      series: [
        { label: 'Session' },
        {
          label: 'Session mean',
          stroke: COLOURS[0],
          width: 0,
          points: { show: true, size: 8, fill: COLOURS[0] },
        },
        { label: 'First-order fit', stroke: COLOURS[1], width: 2, dash: [6, 4], points: { show: false } },
      ],
      legend: { show: true },
      cursor: { drag: { x: false, y: false } },
    }),
    [metric.label, metric.unit],
  );
  return <UPlotChart options={options} data={data} height={200} title={metric.label} testId={`trend-chart-${metric.key}`} />;
}
