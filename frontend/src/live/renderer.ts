/**
 * LiveRenderer: draws the live view on a canvas it owns, once per animation
 * frame at most, straight from the ring's typed arrays (uPlot habit). React
 * never re-renders for a frame.
 *
 * What is drawn (SPEC §5): the band θ_ref ± d/2 as its two edges (upper and
 * lower) with a light fill, revealed only up to now + look-ahead; both
 * terminals' measured angles; a side gauge telling whether the active limb is
 * inside the band. The centre line θ_ref is NOT drawn.
 *
 * The draw function is timed with performance.now(); the stats are on
 * `window.__duetLive` for the bench and the browser tests.
 */
import type { LiveClient } from './client';
import { PALETTE } from './palette';
import { insideBand, timeToX, valueRange, viewWindow, type ViewWindow } from './reveal';
import type { Channel } from './ring';

export interface RendererOptions {
  historyS?: number;
  lookAheadS?: number;
  /** Which terminal the inside/outside cue follows (1 or 2); a function so it follows the state. */
  cueTerminal?: () => 1 | 2;
}

export interface LiveStats {
  frames: number;
  /** Frames drawn with data. */
  drawn: number;
  fps: number;
  drawMsP50: number;
  drawMsP95: number;
  drawMsMax: number;
  frameMsP95: number;
  /** Newest angles (°) and time (s), NaN when unknown. */
  theta1: number;
  theta2: number;
  t: number;
  inside: boolean | null;
  batches: number;
  samples: number;
}

const STATS_N = 600;
/** Largest canvas backing store drawn every frame (≈ 1330 × 750). */
const MAX_PIXELS = 1.0e6;

function percentile(values: Float64Array, n: number, p: number): number {
  if (n === 0) return NaN;
  const sorted = Array.from(values.subarray(0, n)).sort((a, b) => a - b);
  const idx = Math.min(n - 1, Math.max(0, Math.ceil((p / 100) * n) - 1));
  return sorted[idx] as number;
}

declare global {
  interface Window {
    __duetLive?: { stats: () => LiveStats; reset: () => void };
  }
}

export class LiveRenderer {
  private readonly canvas: HTMLCanvasElement;
  private readonly ctx: CanvasRenderingContext2D;
  private readonly client: LiveClient;
  private readonly opts: Required<Omit<RendererOptions, 'cueTerminal'>> & Pick<RendererOptions, 'cueTerminal'>;
  private raf = 0;
  private running = false;
  private widthPx = 0;
  private heightPx = 0;
  private dpr = 1;
  private resizeObserver: ResizeObserver | null = null;
  private lastDrawnTotal = -1;
  private dirty = true;
  // Sticky vertical range (expands, never jitters; reset per task).
  private yLo = -10;
  private yHi = 90;
  // Stats ring.
  private drawMs = new Float64Array(STATS_N);
  private frameMs = new Float64Array(STATS_N);
  private statN = 0;
  private statI = 0;
  private frames = 0;
  private drawn = 0;
  private lastFrameTs = NaN;
  private lastAttrTs = 0;
  private inside: boolean | null = null;
  /** Plot geometry of the last frame (pointer input maps y → degrees with it). */
  plot = { x: 0, y: 0, w: 0, h: 0, lo: -10, hi: 90 };

  constructor(canvas: HTMLCanvasElement, client: LiveClient, opts: RendererOptions = {}) {
    const ctx = canvas.getContext('2d', { alpha: false });
    if (!ctx) throw new Error('canvas 2d context unavailable');
    this.canvas = canvas;
    this.ctx = ctx;
    this.client = client;
    this.opts = { historyS: opts.historyS ?? 8, lookAheadS: opts.lookAheadS ?? 1, cueTerminal: opts.cueTerminal };
  }

  start(): void {
    if (this.running) return;
    this.running = true;
    this.resize();
    if (typeof ResizeObserver !== 'undefined') {
      this.resizeObserver = new ResizeObserver(() => {
        this.resize();
      });
      this.resizeObserver.observe(this.canvas);
    }
    window.__duetLive = { stats: () => this.stats(), reset: () => this.resetStats() };
    this.raf = requestAnimationFrame(this.frame);
  }

  stop(): void {
    this.running = false;
    cancelAnimationFrame(this.raf);
    this.resizeObserver?.disconnect();
    this.resizeObserver = null;
  }

  /** Reset the sticky axis range (a new task starts). */
  resetRange(): void {
    this.yLo = -10;
    this.yHi = 90;
    this.dirty = true;
  }

  resetStats(): void {
    this.statN = 0;
    this.statI = 0;
    this.frames = 0;
    this.drawn = 0;
    this.lastFrameTs = NaN;
  }

  stats(): LiveStats {
    const ring = this.client.ring;
    const n = this.statN;
    let sum = 0;
    for (let i = 0; i < n; i++) sum += this.frameMs[i] as number;
    return {
      frames: this.frames,
      drawn: this.drawn,
      fps: n > 0 && sum > 0 ? (1000 * n) / sum : 0,
      drawMsP50: percentile(this.drawMs, n, 50),
      drawMsP95: percentile(this.drawMs, n, 95),
      drawMsMax: n ? Math.max(...Array.from(this.drawMs.subarray(0, n))) : NaN,
      frameMsP95: percentile(this.frameMs, n, 95),
      theta1: ring.last('theta_1'),
      theta2: ring.last('theta_2'),
      t: ring.lastTime,
      inside: this.inside,
      batches: this.client.batches,
      samples: ring.total,
    };
  }

  /** Degrees at a client-space y coordinate (pointer input), clamped to the plot. */
  yToDegrees(clientY: number): number {
    const rect = this.canvas.getBoundingClientRect();
    const y = ((clientY - rect.top) / Math.max(1, rect.height)) * this.heightPx;
    const p = this.plot;
    const frac = Math.min(1, Math.max(0, (p.y + p.h - y) / Math.max(1, p.h)));
    return p.lo + frac * (p.hi - p.lo);
  }

  private resize(): void {
    const rect = this.canvas.getBoundingClientRect();
    // Backing store: device pixels, capped at MAX_PIXELS (a big screen is then
    // drawn slightly softer rather than slower; raster cost grows with area).
    const want = Math.max(1, Math.min(2, window.devicePixelRatio || 1));
    const area = Math.max(1, rect.width * rect.height);
    this.dpr = Math.max(0.5, Math.min(want, Math.sqrt(MAX_PIXELS / area)));
    const w = Math.max(1, Math.round(rect.width * this.dpr));
    const h = Math.max(1, Math.round(rect.height * this.dpr));
    if (w !== this.widthPx || h !== this.heightPx) {
      this.widthPx = w;
      this.heightPx = h;
      this.canvas.width = w;
      this.canvas.height = h;
      this.dirty = true;
    }
  }

  private frame = (ts: number): void => {
    if (!this.running) return;
    this.raf = requestAnimationFrame(this.frame);
    this.frames++;
    const ring = this.client.ring;
    // Nothing new and nothing resized: skip the draw (an idle view costs nothing).
    if (ring.total === this.lastDrawnTotal && !this.dirty) {
      this.lastFrameTs = ts;
      return;
    }
    const t0 = performance.now();
    this.draw();
    const dt = performance.now() - t0;
    this.lastDrawnTotal = ring.total;
    this.dirty = false;
    this.drawn++;
    if (!Number.isNaN(this.lastFrameTs)) {
      this.drawMs[this.statI] = dt;
      this.frameMs[this.statI] = ts - this.lastFrameTs;
      this.statI = (this.statI + 1) % STATS_N;
      this.statN = Math.min(STATS_N, this.statN + 1);
    }
    this.lastFrameTs = ts;
    if (ts - this.lastAttrTs > 100) {
      // Cheap read-back hooks for tests (10 Hz, not per frame).
      this.lastAttrTs = ts;
      const d = this.canvas.dataset;
      d.theta1 = ring.last('theta_1').toFixed(2);
      d.theta2 = ring.last('theta_2').toFixed(2);
      d.t = ring.lastTime.toFixed(3);
      d.inside = this.inside === null ? 'unknown' : String(this.inside);
    }
  };

  /** One full redraw (public for tests). */
  draw(): void {
    const ctx = this.ctx;
    const W = this.widthPx;
    const H = this.heightPx;
    const dpr = this.dpr;
    ctx.fillStyle = PALETTE.background;
    ctx.fillRect(0, 0, W, H);
    const ring = this.client.ring;
    const gaugeW = Math.round(70 * dpr);
    const padL = Math.round(56 * dpr);
    const padR = gaugeW + Math.round(24 * dpr);
    const padT = Math.round(16 * dpr);
    const padB = Math.round(36 * dpr);
    const px = padL;
    const py = padT;
    const pw = Math.max(10, W - padL - padR);
    const ph = Math.max(10, H - padT - padB);

    if (ring.total === 0) {
      this.plot = { x: px, y: py, w: pw, h: ph, lo: this.yLo, hi: this.yHi };
      this.drawAxes(px, py, pw, ph, this.yLo, this.yHi, null);
      return;
    }
    const now = ring.lastTime;
    const win = viewWindow(now, { historyS: this.opts.historyS, lookAheadS: this.opts.lookAheadS });
    const iFrom = ring.lowerBound(win.t0);
    const iTo = ring.total;
    const preview = this.client.preview;

    // Vertical range: sticky, covering what is visible.
    let vmin = Infinity;
    let vmax = -Infinity;
    // About one point per 2 device pixels: smooth lines, bounded work on large screens.
    const step = Math.max(1, Math.floor((iTo - iFrom) / Math.max(1, pw / 2)));
    const chans: Channel[] = ['theta_1', 'theta_2', 'theta_upper', 'theta_lower'];
    for (const c of chans) {
      const col = ring.ch[c];
      const cap = ring.capacity;
      for (let i = iFrom; i < iTo; i += step) {
        const v = col[i % cap] as number;
        if (v < vmin) vmin = v;
        if (v > vmax) vmax = v;
      }
    }
    if (preview) {
      const [a, b] = preview.revealedRange(win.t0, win.t1, win.revealUntil);
      for (let i = a; i < b; i++) {
        const u = preview.upper[i] as number;
        const l = preview.lower[i] as number;
        if (u > vmax) vmax = u;
        if (l < vmin) vmin = l;
      }
    }
    const [lo, hi] = valueRange(vmin, vmax);
    if (lo < this.yLo) this.yLo = Math.floor(lo / 10) * 10;
    if (hi > this.yHi) this.yHi = Math.ceil(hi / 10) * 10;
    const yLo = this.yLo;
    const yHi = this.yHi;
    this.plot = { x: px, y: py, w: pw, h: ph, lo: yLo, hi: yHi };
    const yOf = (v: number) => py + ph - ((v - yLo) / (yHi - yLo)) * ph;
    const xOf = (t: number) => timeToX(t, win, px, pw);

    this.drawAxes(px, py, pw, ph, yLo, yHi, win);

    // No clip(): x stays inside the plot by construction and the sticky range
    // covers every visible value (clipping is costly in software raster).

    // --- band: from the preview (revealed up to now + look-ahead), else as streamed.
    ctx.lineWidth = 3 * dpr;
    ctx.lineJoin = 'bevel';
    if (preview) {
      const [a, b] = preview.revealedRange(win.t0, win.t1, win.revealUntil);
      if (b > a) {
        const pstep = Math.max(1, Math.floor((b - a) / Math.max(1, pw / 2)));
        this.drawBand(
          a,
          b,
          pstep,
          (i) => preview.t0 + i * preview.dt,
          (i) => preview.upper[i] as number,
          (i) => preview.lower[i] as number,
          xOf,
          yOf,
        );
      }
    } else {
      const cap = ring.capacity;
      const up = ring.ch.theta_upper;
      const lw = ring.ch.theta_lower;
      this.drawBand(
        iFrom,
        iTo,
        step,
        (i) => ring.t[i % cap] as number,
        (i) => up[i % cap] as number,
        (i) => lw[i % cap] as number,
        xOf,
        yOf,
      );
    }

    // --- terminals
    this.drawTrace('theta_1', iFrom, iTo, step, PALETTE.terminal1, xOf, yOf, []);
    this.drawTrace('theta_2', iFrom, iTo, step, PALETTE.terminal2, xOf, yOf, [10 * dpr, 6 * dpr]);

    // "now" line
    const xNow = xOf(now);
    ctx.strokeStyle = PALETTE.now;
    ctx.lineWidth = 1 * dpr;
    ctx.setLineDash([4 * dpr, 4 * dpr]);
    ctx.beginPath();
    ctx.moveTo(xNow, py);
    ctx.lineTo(xNow, py + ph);
    ctx.stroke();
    ctx.setLineDash([]);

    // --- inside/outside cue for the active limb
    const cue = this.opts.cueTerminal?.() ?? 1;
    const theta = ring.last(cue === 1 ? 'theta_1' : 'theta_2');
    let upNow = ring.last('theta_upper');
    let lowNow = ring.last('theta_lower');
    if (preview && Number.isNaN(upNow)) {
      const i = Math.round((now - preview.t0) / preview.dt);
      if (i >= 0 && i < preview.length) {
        upNow = preview.upper[i] as number;
        lowNow = preview.lower[i] as number;
      }
    }
    this.inside = insideBand(theta, lowNow, upNow);
    const headColor = cue === 1 ? PALETTE.terminal1 : PALETTE.terminal2;
    this.drawHeads(xNow, yOf, ring.last('theta_1'), ring.last('theta_2'), cue);
    this.drawGauge(W - gaugeW - Math.round(8 * dpr), py, gaugeW, ph, yOf, theta, lowNow, upNow, headColor);
  }

  private drawBand(
    a: number,
    b: number,
    step: number,
    tOf: (i: number) => number,
    upOf: (i: number) => number,
    lowOf: (i: number) => number,
    xOf: (t: number) => number,
    yOf: (v: number) => number,
  ): void {
    const ctx = this.ctx;
    const ok = (i: number) => !Number.isNaN(upOf(i)) && !Number.isNaN(lowOf(i));
    // Runs of known samples (on a step grid): fill between the edges, then stroke each edge.
    let i = a;
    while (i < b) {
      while (i < b && !ok(i)) i++;
      if (i >= b) break;
      const s = i;
      let e = i;
      while (i < b && ok(i)) {
        e = i;
        i += step;
      }
      ctx.beginPath();
      for (let k = s; k <= e; k += step) {
        if (k === s) ctx.moveTo(xOf(tOf(k)), yOf(upOf(k)));
        else ctx.lineTo(xOf(tOf(k)), yOf(upOf(k)));
      }
      for (let k = e; k >= s; k -= step) ctx.lineTo(xOf(tOf(k)), yOf(lowOf(k)));
      ctx.closePath();
      ctx.fillStyle = PALETTE.bandFill;
      ctx.fill();
      ctx.strokeStyle = PALETTE.band;
      for (const edge of [upOf, lowOf]) {
        ctx.beginPath();
        ctx.moveTo(xOf(tOf(s)), yOf(edge(s)));
        for (let k = s + step; k <= e; k += step) ctx.lineTo(xOf(tOf(k)), yOf(edge(k)));
        ctx.stroke();
      }
    }
  }

  private drawTrace(
    channel: Channel,
    a: number,
    b: number,
    step: number,
    color: string,
    xOf: (t: number) => number,
    yOf: (v: number) => number,
    dash: number[],
  ): void {
    const ctx = this.ctx;
    const ring = this.client.ring;
    const col = ring.ch[channel];
    const cap = ring.capacity;
    ctx.strokeStyle = color;
    ctx.lineWidth = 4 * this.dpr;
    ctx.setLineDash(dash);
    ctx.beginPath();
    let pen = false;
    for (let i = a; i < b; i += step) {
      const v = col[i % cap] as number;
      if (Number.isNaN(v)) {
        pen = false;
        continue;
      }
      const x = xOf(ring.t[i % cap] as number);
      const y = yOf(v);
      if (pen) ctx.lineTo(x, y);
      else ctx.moveTo(x, y);
      pen = true;
    }
    // Always end exactly at the newest sample.
    const lastV = col[(b - 1) % cap] as number;
    if (pen && !Number.isNaN(lastV)) ctx.lineTo(xOf(ring.t[(b - 1) % cap] as number), yOf(lastV));
    ctx.stroke();
    ctx.setLineDash([]);
  }

  private drawHeads(x: number, yOf: (v: number) => number, th1: number, th2: number, cue: 1 | 2): void {
    const ctx = this.ctx;
    const r = 9 * this.dpr;
    const heads: [number, string, 1 | 2][] = [
      [th1, PALETTE.terminal1, 1],
      [th2, PALETTE.terminal2, 2],
    ];
    for (const [v, color, side] of heads) {
      if (Number.isNaN(v)) continue;
      ctx.beginPath();
      ctx.arc(x, yOf(v), side === cue ? r : r * 0.7, 0, Math.PI * 2);
      if (side === cue && this.inside === false) {
        // Outside the band: a hollow ring (shape, not only colour).
        ctx.fillStyle = PALETTE.background;
        ctx.fill();
        ctx.lineWidth = 4 * this.dpr;
        ctx.strokeStyle = color;
        ctx.stroke();
      } else {
        ctx.fillStyle = color;
        ctx.fill();
      }
    }
  }

  private drawGauge(
    x: number,
    y: number,
    w: number,
    h: number,
    yOf: (v: number) => number,
    theta: number,
    low: number,
    up: number,
    color: string,
  ): void {
    const ctx = this.ctx;
    const dpr = this.dpr;
    ctx.fillStyle = '#f3f5f8';
    ctx.fillRect(x, y, w, h);
    ctx.strokeStyle = PALETTE.grid;
    ctx.lineWidth = 1 * dpr;
    ctx.strokeRect(x + 0.5, y + 0.5, w - 1, h - 1);
    if (!Number.isNaN(low) && !Number.isNaN(up)) {
      const yu = yOf(up);
      const yl = yOf(low);
      ctx.fillStyle = this.inside ? PALETTE.band : PALETTE.bandFill;
      ctx.fillRect(x + 4 * dpr, yu, w - 8 * dpr, Math.max(2 * dpr, yl - yu));
      ctx.strokeStyle = PALETTE.band;
      ctx.lineWidth = 3 * dpr;
      ctx.strokeRect(x + 4 * dpr, yu, w - 8 * dpr, Math.max(2 * dpr, yl - yu));
    }
    if (!Number.isNaN(theta)) {
      const yt = yOf(theta);
      ctx.fillStyle = this.inside === false ? PALETTE.outside : color;
      ctx.beginPath();
      // A pointer triangle at the limb's angle.
      ctx.moveTo(x - 2 * dpr, yt);
      ctx.lineTo(x + 18 * dpr, yt - 11 * dpr);
      ctx.lineTo(x + 18 * dpr, yt + 11 * dpr);
      ctx.closePath();
      ctx.fill();
      ctx.fillRect(x + 18 * dpr, yt - 3 * dpr, w - 22 * dpr, 6 * dpr);
    }
  }

  private drawAxes(px: number, py: number, pw: number, ph: number, lo: number, hi: number, win: ViewWindow | null): void {
    const ctx = this.ctx;
    const dpr = this.dpr;
    ctx.strokeStyle = PALETTE.grid;
    ctx.lineWidth = 1 * dpr;
    ctx.fillStyle = PALETTE.axis;
    ctx.font = `${Math.round(16 * dpr)}px system-ui, sans-serif`;
    ctx.textAlign = 'right';
    ctx.textBaseline = 'middle';
    const span = hi - lo;
    const tick = span > 120 ? 30 : span > 60 ? 20 : 10;
    for (let v = Math.ceil(lo / tick) * tick; v <= hi; v += tick) {
      const y = py + ph - ((v - lo) / span) * ph;
      ctx.beginPath();
      ctx.moveTo(px, Math.round(y) + 0.5);
      ctx.lineTo(px + pw, Math.round(y) + 0.5);
      ctx.stroke();
      ctx.fillText(`${v}°`, px - 8 * dpr, y);
    }
    ctx.strokeStyle = PALETTE.axis;
    ctx.strokeRect(px + 0.5, py + 0.5, pw - 1, ph - 1);
    if (win) {
      ctx.textAlign = 'center';
      ctx.textBaseline = 'top';
      const xNow = timeToX(win.now, win, px, pw);
      ctx.fillText('now', xNow, py + ph + 8 * dpr);
      ctx.textAlign = 'left';
      ctx.fillText(`−${Math.round(win.now - win.t0)} s`, px + 4 * dpr, py + ph + 8 * dpr);
    }
  }
}
