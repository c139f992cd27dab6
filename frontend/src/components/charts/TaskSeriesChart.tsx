import { useMemo, type ReactNode } from 'react';
import type uPlot from 'uplot';

import type { MetricInfo, ProgressTask } from '../../api/client';
import { axisKind, axisRange, COLOURS, legendValue } from './format';
import { axisTitle } from './metricLabel';
import { UPlotChart } from './UPlotChart';

/** One metric task by task within a session (x = order of the attempts). */
export function TaskSeriesChart({ metric, tasks, title }: { metric: MetricInfo; tasks: ProgressTask[]; title: ReactNode }) {
  const data = useMemo<uPlot.AlignedData>(
    () => [tasks.map((_t, i) => i + 1), tasks.map((t) => t.values[metric.key] ?? null)],
    [tasks, metric.key],
  );
  const options = useMemo<Omit<uPlot.Options, 'width' | 'height'>>(() => {
    const kind = axisKind(metric.key);
    return {
      scales: {
        x: { time: false, range: (_u, lo, hi) => (lo === hi ? [lo - 1, hi + 1] : [lo - 0.5, hi + 0.5]) },
        y: { range: (_u, lo, hi) => axisRange(lo, hi, kind) },
      },
      axes: [
        { label: 'Task attempt (in order)', values: (_u, vals) => vals.map((v) => (Number.isInteger(v) ? String(v) : '')) },
        { label: axisTitle(metric), size: 56, labelSize: 22 },
      ],
      series: [
        { label: 'Attempt', value: (_u, v) => legendValue(v) },
        { label: metric.label, value: (_u, v) => legendValue(v), stroke: COLOURS[2], width: 2, points: { show: true, size: 7, fill: COLOURS[2] } },
      ],
    };
  }, [metric]);
  return <UPlotChart options={options} data={data} height={300} title={title} testId="task-series-chart" zoom />;
}
