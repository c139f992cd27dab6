import { useMemo } from 'react';
import type uPlot from 'uplot';

import type { MetricInfo, ProgressTask } from '../../api/client';
import { COLOURS } from './format';
import { UPlotChart } from './UPlotChart';

/** One metric task by task within a session (x = order of the attempts). */
export function TaskSeriesChart({ metric, tasks, title }: { metric: MetricInfo; tasks: ProgressTask[]; title: string }) {
  const data = useMemo<uPlot.AlignedData>(
    () => [tasks.map((_t, i) => i + 1), tasks.map((t) => t.values[metric.key] ?? null)],
    [tasks, metric.key],
  );
  const options = useMemo<Omit<uPlot.Options, 'width' | 'height'>>(
    () => ({
      scales: { x: { time: false } },
      axes: [
        { label: 'Task attempt (in order)', values: (_u, vals) => vals.map((v) => (Number.isInteger(v) ? String(v) : '')) },
        { label: metric.unit ? `${metric.label} (${metric.unit})` : metric.label, size: 60 },
      ],
      series: [
        { label: 'Attempt' },
        { label: metric.label, stroke: COLOURS[2], width: 2, points: { show: true, size: 7, fill: COLOURS[2] } },
      ],
      cursor: { drag: { x: false, y: false } },
    }),
    [metric.label, metric.unit],
  );
  return <UPlotChart options={options} data={data} height={200} title={title} testId="task-series-chart" />;
}
