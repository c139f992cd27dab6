import { useEffect, useLayoutEffect, useRef, useState, type ReactNode } from 'react';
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
  title?: ReactNode;
  testId?: string;
  /**
   * Drag across the plot to zoom in on x; a "Reset zoom" button (and a
   * double-click) shows everything again. Off for charts that handle a drag
   * themselves (onZoom).
   */
  zoom?: boolean;
  /** Called after a drag-zoom on x (min, max), or with null when the zoom is reset. */
  onZoom?: (range: { min: number; max: number } | null) => void;
}

/**
 * A uPlot chart that owns its canvas: created once per options object, fed new
 * columns with setData (no React re-render of the plot), resized with its box.
 */
export function UPlotChart({ options, data, height = 300, title, testId, onZoom, zoom = false }: UPlotChartProps) {
  const box = useRef<HTMLDivElement>(null);
  const plot = useRef<uPlot | null>(null);
  // The newest callback and data for the plot's own hooks and the create effect: set after
  // each commit, before effects run (not during render, which React may repeat or discard).
  const zoomRef = useRef(onZoom);
  const dataRef = useRef(data);
  useLayoutEffect(() => {
    zoomRef.current = onZoom;
    dataRef.current = data;
  }, [onZoom, data]);
  const [zoomed, setZoomedState] = useState(false);
  const zoomedRef = useRef(false);
  // Only a real change re-renders (uPlot calls setScale on every draw).
  const setZoomed = (value: boolean) => {
    if (zoomedRef.current === value) return;
    zoomedRef.current = value;
    setZoomedState(value);
  };
  // The data the plot was created with: the data effect need not draw it a second time.
  const drawnData = useRef<uPlot.AlignedData | null>(null);

  useEffect(() => {
    const el = box.current;
    if (!el) return;
    const width = Math.max(el.clientWidth || 0, 320);
    const hooks: uPlot.Hooks.Arrays = {
      ...(options.hooks ?? {}),
      setScale: [
        ...(options.hooks?.setScale ?? []),
        (u: uPlot, key: string) => {
          if (key !== 'x') return;
          setZoomed(isZoomed(u));
        },
      ],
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
    const cursor: uPlot.Cursor | undefined = zoom
      ? { ...(options.cursor ?? {}), drag: { x: true, y: false, setScale: true } }
      : options.cursor;
    drawnData.current = dataRef.current;
    const made = new uPlot({ ...options, cursor, width, height, hooks }, dataRef.current, el);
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
  }, [options, height, zoom]);

  useEffect(() => {
    if (!plot.current || drawnData.current === data) return;
    drawnData.current = data;
    plot.current.setData(data);
    setZoomed(false);
  }, [data]);

  function resetZoom() {
    const u = plot.current;
    if (!u) return;
    u.setData(u.data, true);
    setZoomed(false);
  }

  return (
    <figure className="chart" data-testid={testId} data-zoomed={zoomed ? 'true' : 'false'}>
      {(title || zoom) && (
        <div className="chart__head">
          {title && <figcaption className="chart__title">{title}</figcaption>}
          {zoom && (
            <button
              type="button"
              className="button button--small chart__reset no-print"
              data-testid="chart-reset-zoom"
              disabled={!zoomed}
              onClick={resetZoom}
              title="Drag across the chart to zoom in; this shows all sessions again"
            >
              Reset zoom
            </button>
          )}
        </div>
      )}
      <div ref={box} className="chart__plot" style={{ minHeight: height }} />
      {zoom && <p className="chart__hint no-print">{zoomed ? 'Zoomed in.' : 'Drag across the chart to zoom in.'}</p>}
    </figure>
  );
}

/** True when the x scale shows less than the whole data range. */
function isZoomed(u: uPlot): boolean {
  const xs = u.data[0];
  if (!xs || xs.length < 2) return false;
  const lo = xs[0] as number;
  const hi = xs[xs.length - 1] as number;
  const eps = (hi - lo) * 1e-6;
  const scale = u.scales.x;
  if (!scale) return false;
  const { min, max } = scale;
  return min != null && max != null && (min > lo + eps || max < hi - eps);
}
