import { useEffect, useRef } from 'react';
import uPlot from 'uplot';
import 'uplot/dist/uPlot.min.css';

import './charts.css';

let drawable: boolean | null = null;
function canDraw(): boolean {
  if (drawable === null) {
    try {
      drawable = document.createElement('canvas').getContext('2d') != null;
    } catch {
      drawable = false;
    }
  }
  return drawable;
}

export interface UPlotChartProps {
  /** uPlot options without width/height (the chart fills its container's width). */
  options: Omit<uPlot.Options, 'width' | 'height'>;
  /** Columnar data: x first, then one array per series (null = gap). */
  data: uPlot.AlignedData;
  height?: number;
  title?: string;
  testId?: string;
  /** Called after a drag-zoom on x (min, max), or with null when the zoom is reset. */
  onZoom?: (range: { min: number; max: number } | null) => void;
}

/**
 * A uPlot chart that owns its canvas: created once per options object, fed new
 * columns with setData (no React re-render of the plot), resized with its box.
 */
export function UPlotChart({ options, data, height = 220, title, testId, onZoom }: UPlotChartProps) {
  const box = useRef<HTMLDivElement>(null);
  const plot = useRef<uPlot | null>(null);
  const zoomRef = useRef(onZoom);
  zoomRef.current = onZoom;
  const dataRef = useRef(data);
  dataRef.current = data;

  useEffect(() => {
    const el = box.current;
    if (!el) return;
    const width = Math.max(el.clientWidth || 0, 320);
    const hooks: uPlot.Hooks.Arrays = {
      ...(options.hooks ?? {}),
      setSelect: [
        ...(options.hooks?.setSelect ?? []),
        (u: uPlot) => {
          if (u.select.width > 2 && zoomRef.current) {
            const min = u.posToVal(u.select.left, 'x');
            const max = u.posToVal(u.select.left + u.select.width, 'x');
            zoomRef.current({ min, max });
          }
        },
      ],
    };
    if (!canDraw()) {
      // No 2-D canvas (e.g. a DOM without one): the tables beside the chart still carry the data.
      el.textContent = 'Chart unavailable in this browser.';
      return;
    }
    const made = new uPlot({ ...options, width, height, hooks }, dataRef.current, el);
    plot.current = made;
    let observer: ResizeObserver | null = null;
    if (typeof ResizeObserver !== 'undefined') {
      observer = new ResizeObserver(() => {
        const w = Math.max(el.clientWidth || 0, 320);
        if (Math.abs(w - made.width) > 1) made.setSize({ width: w, height });
      });
      observer.observe(el);
    }
    return () => {
      observer?.disconnect();
      made.destroy();
      plot.current = null;
    };
  }, [options, height]);

  useEffect(() => {
    plot.current?.setData(data);
  }, [data]);

  return (
    <figure className="chart" data-testid={testId}>
      {title && <figcaption className="chart__title">{title}</figcaption>}
      <div ref={box} className="chart__plot" />
    </figure>
  );
}
