import { useMemo } from 'react';
import type uPlot from 'uplot';

import type { MetricInfo, ProgressSession, Trend } from '../../api/client';
import { axisKind, axisRange, COLOURS, legendValue } from './format';
import { axisTitle, metricTerm } from './metricLabel';
import { UPlotChart } from './UPlotChart';

/**
 * One metric across sessions: the session values (points) and the trend line
 * (first-order fit). The y-axis keeps its natural range (score 0–100, errors
 * from 0); drag across to zoom in on some sessions, "Reset zoom" to go back.
 */
export function MetricTrendChart({ metric, sessions, trend, height = 300 }: { metric: MetricInfo; sessions: ProgressSession[]; trend?: Trend; height?: number }) {
  const data = useMemo<uPlot.AlignedData>(() => {
    const xs = sessions.map((s) => s.session_number);
    const ys = sessions.map((s) => s.values[metric.key] ?? null);
    const fit = xs.map((x) =>
      trend && trend.slope != null && trend.intercept != null ? trend.intercept + trend.slope * x : null,
    );
    return [xs, ys, fit];
  }, [sessions, metric.key, trend]);

  const options = useMemo<Omit<uPlot.Options, 'width' | 'height'>>(() => {
    const kind = axisKind(metric.key);
    return {
      scales: {
        x: { time: false, range: (_u, lo, hi) => (lo === hi ? [lo - 1, hi + 1] : [lo - 0.5, hi + 0.5]) },
        y: { range: (_u, lo, hi) => axisRange(lo, hi, kind) },
      },
      axes: [
        { label: 'Session', incrs: [1, 2, 5, 10], values: (_u, vals) => vals.map((v) => (Number.isInteger(v) ? String(v) : '')) },
        { label: axisTitle(metric), size: 56, labelSize: 22 },
      ],
      series: [
        { label: 'Session', value: (_u, v) => legendValue(v) },
        {
          label: 'Session mean',
          value: (_u, v) => legendValue(v),
          stroke: COLOURS[0],
          width: 0,
          points: { show: true, size: 8, fill: COLOURS[0] },
        },
        { label: 'Trend line', value: (_u, v) => legendValue(v), stroke: COLOURS[1], width: 2, dash: [6, 4], points: { show: false } },
      ],
      legend: { show: true },
    };
  }, [metric]);
  return <UPlotChart options={options} data={data} height={height} title={metricTerm(metric)} testId={`trend-chart-${metric.key}`} zoom />;
}
