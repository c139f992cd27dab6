import { useMemo } from 'react';
import type uPlot from 'uplot';

import { COLOURS } from './format';
import { UPlotChart } from './UPlotChart';

export type Columns = Record<string, number[]>;

/**
 * Trajectory replay: the reference band (upper and lower references, filled
 * between) and both terminals' measured angles. The centre line θ_ref is not
 * drawn (SPEC §5). Drag to zoom: the parent fetches that window at full rate.
 */
export function TrajectoryChart({ columns, onZoom }: { columns: Columns; onZoom?: (r: { min: number; max: number } | null) => void }) {
  const data = useMemo<uPlot.AlignedData>(
    () => [
      columns.t_s ?? [],
      columns.theta_upper_deg ?? [],
      columns.theta_lower_deg ?? [],
      columns.theta_1_deg ?? [],
      columns.theta_2_deg ?? [],
    ],
    [columns],
  );
  const options = useMemo<Omit<uPlot.Options, 'width' | 'height'>>(
    () => ({
      scales: { x: { time: false } },
      axes: [{ label: 'Time (s)' }, { label: 'Angle (°)', size: 55 }],
      series: [
        { label: 't (s)' },
        { label: 'Upper reference', stroke: '#5f6b7a', width: 1 },
        { label: 'Lower reference', stroke: '#5f6b7a', width: 1 },
        { label: 'Terminal 1 (left)', stroke: COLOURS[0], width: 1.5 },
        { label: 'Terminal 2 (right)', stroke: COLOURS[1], width: 1.5, dash: [5, 3] },
      ],
      bands: [{ series: [1, 2], fill: 'rgba(95, 107, 122, 0.18)' }],
      cursor: { drag: { x: true, y: false, setScale: false } },
    }),
    [],
  );
  return <UPlotChart options={options} data={data} height={300} title="Trajectory replay" testId="trajectory-chart" onZoom={onZoom} />;
}
