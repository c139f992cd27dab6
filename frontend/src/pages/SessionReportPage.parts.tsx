/**
 * Pieces of the session report that the printed copy needs: the event timeline
 * in sentences, and a trajectory drawn as SVG from the task's first to its last
 * sample, so it scales to the paper's width (a canvas sized for the screen is cut
 * off at the page edge) and its axis labels are text in the PDF.
 */
import type { SessionReport, TaskOut, TimelineItem } from '../api/client';
import type { Columns } from '../components/charts/TrajectoryChart';

export function attemptName(t: Pick<TaskOut, 'kind' | 'task_index' | 'attempt'>): string {
  return `${t.kind === 'practice' ? 'Practice' : 'Task'} ${t.task_index + 1}${t.attempt > 1 ? ` (attempt ${t.attempt})` : ''}`;
}

/** "m:ss" since the session's first task started. */
export function mmss(seconds: number): string {
  const s = Math.max(0, Math.round(seconds));
  return `${Math.floor(s / 60)}:${String(s % 60).padStart(2, '0')}`;
}

/** Clock time of day, as the clinic's wall clock shows it. */
export function clock(iso: string): string {
  const d = new Date(iso);
  return Number.isNaN(d.getTime()) ? iso : d.toLocaleTimeString(undefined, { hour: '2-digit', minute: '2-digit', second: '2-digit' });
}

export interface TimelineSentence {
  /** ISO time of the event. */
  at: string;
  /** Seconds since the first task started (negative before it). */
  t_s: number;
  kind: 'session' | 'start' | 'end' | 'pause' | 'stop' | 'fault' | 'resume' | 'event';
  text: string;
}

/** Why a task was cut short, as the timeline says it. */
function stopSentence(reason: string | null | undefined, name: string): { kind: TimelineSentence['kind']; text: string } {
  const r = (reason ?? '').trim();
  if (/^paused/i.test(r)) {
    const why = r.replace(/^paused\s*(by (the )?therapist)?[:\s]*/i, '');
    return { kind: 'pause', text: why ? `Paused (${why}) — ${name} stopped` : `Paused by the therapist — ${name} stopped` };
  }
  if (/^stopped by/i.test(r)) return { kind: 'stop', text: `Stopped by the therapist — ${name} stopped` };
  const fault = r.replace(/^fault:\s*/i, '');
  return { kind: 'fault', text: `Fault: ${fault || 'no reason given'} — ${name} stopped` };
}

/** Events the start and stop sentences already say. */
const QUIET_EVENTS = new Set(['task_start', 'task_abort']);

function eventText(label: string): string {
  // "Task 1: align" → "Task 1: align"; underscores read as spaces.
  return label.replace(/_/g, ' ');
}

/**
 * The session's events in words, oldest first: session start and end, each
 * task's start and result, pauses, stops and faults, and the resume that
 * follows one (the next attempt starting after a task was cut short).
 */
export function timelineSentences(report: SessionReport): TimelineSentence[] {
  const items: TimelineItem[] = report.timeline;
  const attempts = new Map(report.phases.flatMap((p) => p.attempts).map((t) => [t.id, t]));
  const first = items[0];
  const t0 = first ? new Date(first.at).getTime() - first.t_session_s * 1000 : null;
  const since = (iso: string) => (t0 === null ? 0 : (new Date(iso).getTime() - t0) / 1000);
  const out: TimelineSentence[] = [];
  const s = report.session;
  if (s.started_at) out.push({ at: s.started_at, t_s: since(s.started_at), kind: 'session', text: 'Session started' });
  const multiPhase = report.phases.length > 1;
  let held = false;
  for (const item of items) {
    const task = attempts.get(item.task_id);
    const name = (task ? attemptName(task) : `Task ${item.task_index + 1}`) + (multiPhase ? ` of phase ${item.phase_index + 1}` : '');
    if (item.kind === 'start') {
      out.push({
        at: item.at,
        t_s: item.t_session_s,
        kind: held ? 'resume' : 'start',
        text: held ? `Resumed — ${name} started` : `${name} started`,
      });
      held = false;
    } else if (item.kind === 'end') {
      const score = task?.metrics.score;
      const result =
        task?.kind === 'practice' ? '' : task?.passed === true ? ' (passed)' : task?.passed === false ? ' (below 60)' : '';
      out.push({
        at: item.at,
        t_s: item.t_session_s,
        kind: 'end',
        text: `${name} ended${score != null && Number.isFinite(score) ? ` — score ${score.toFixed(1)}${result}` : ''}`,
      });
    } else if (item.kind === 'fault') {
      const detail = item.detail ?? {};
      const reason = typeof detail.fault_reason === 'string' ? detail.fault_reason : task?.fault_reason;
      const { kind, text } = stopSentence(reason, name);
      out.push({ at: item.at, t_s: item.t_session_s, kind, text });
      held = true;
    } else {
      const what = item.label.split(': ').pop() ?? item.label;
      if (QUIET_EVENTS.has(what)) continue;
      out.push({ at: item.at, t_s: item.t_session_s, kind: 'event', text: eventText(item.label) });
    }
  }
  // Tasks in time order (stable: a start stays before what happened at the same moment).
  const ordered = out
    .map((sentence, i) => ({ sentence, i, t: new Date(sentence.at).getTime() }))
    .sort((a, b) => (a.sentence.kind === 'session' ? -1 : 0) - (b.sentence.kind === 'session' ? -1 : 0) || a.t - b.t || a.i - b.i)
    .map(({ sentence }) => sentence);
  // The session's end closes the list, at whatever time it was reported (a rig that
  // uploads late, or a simulated session, can report its end before its last task's).
  const end = s.ended_at ?? s.interrupted_at;
  if (end) {
    const text =
      s.status === 'completed'
        ? 'Session completed'
        : s.status === 'aborted'
          ? `Session stopped${s.status_reason ? `: ${s.status_reason}` : ''}`
          : s.status === 'interrupted'
            ? `Session interrupted: ${s.status_reason ?? 'the rig stopped reporting'}`
            : `Session ${s.status}`;
    ordered.push({ at: end, t_s: since(end), kind: 'session', text });
  }
  return ordered;
}

/** Round "nice" tick step for a span (1, 2, 2.5, 5 × 10^k). */
export function niceStep(span: number, maxTicks: number): number {
  if (!(span > 0)) return 1;
  const raw = span / Math.max(1, maxTicks);
  const mag = 10 ** Math.floor(Math.log10(raw));
  for (const m of [1, 2, 2.5, 5, 10]) if (m * mag >= raw) return m * mag;
  return 10 * mag;
}

function ticks(lo: number, hi: number, maxTicks: number): number[] {
  const step = niceStep(hi - lo, maxTicks);
  const out: number[] = [];
  for (let v = Math.ceil(lo / step - 1e-9) * step; v <= hi + step * 1e-6; v += step) out.push(Math.abs(v) < 1e-9 ? 0 : v);
  return out;
}

function label(v: number): string {
  return Number.isInteger(v) ? String(v) : v.toFixed(1);
}

const W = 720;
const H = 180;
const PAD = { left: 46, right: 10, top: 6, bottom: 32 };

/**
 * A static trajectory for paper: the reference band and both terminals from
 * the first to the last sample, x-axis ticks in seconds up to the task's end.
 */
export function PrintTrajectory({ task, columns }: { task: TaskOut; columns: Columns }) {
  const t = columns.t_s ?? [];
  const series = {
    upper: columns.theta_upper_deg ?? [],
    lower: columns.theta_lower_deg ?? [],
    th1: columns.theta_1_deg ?? [],
    th2: columns.theta_2_deg ?? [],
  };
  const n = t.length;
  if (n < 2) return null;
  const t0 = t[0] ?? 0;
  const tEnd = t[n - 1] ?? 0;
  // The axis runs to the first round tick at or past the task's end, so its last label is ≥ the length.
  const span = Math.max(tEnd, task.duration_s);
  const xStep = niceStep(span, 10);
  const xHi = Math.max(xStep, Math.ceil(span / xStep - 1e-9) * xStep);
  let yLo = Infinity;
  let yHi = -Infinity;
  for (const arr of Object.values(series))
    for (const v of arr)
      if (Number.isFinite(v)) {
        yLo = Math.min(yLo, v);
        yHi = Math.max(yHi, v);
      }
  if (!Number.isFinite(yLo)) return null;
  const yPad = Math.max(1, (yHi - yLo) * 0.05);
  yLo -= yPad;
  yHi += yPad;
  const x = (v: number) => PAD.left + ((v - 0) / (xHi - 0 || 1)) * (W - PAD.left - PAD.right);
  const y = (v: number) => H - PAD.bottom - ((v - yLo) / (yHi - yLo)) * (H - PAD.top - PAD.bottom);
  const path = (ys: number[]) => {
    let d = '';
    for (let i = 0; i < n; i++) {
      const v = ys[i];
      if (v === undefined || !Number.isFinite(v)) continue;
      d += `${d === '' ? 'M' : 'L'}${x(t[i] ?? 0).toFixed(1)},${y(v).toFixed(1)}`;
    }
    return d;
  };
  const band = (() => {
    const up: string[] = [];
    const down: string[] = [];
    for (let i = 0; i < n; i++) {
      const u = series.upper[i];
      const l = series.lower[i];
      if (u === undefined || l === undefined || !Number.isFinite(u) || !Number.isFinite(l)) continue;
      up.push(`${x(t[i] ?? 0).toFixed(1)},${y(u).toFixed(1)}`);
      down.unshift(`${x(t[i] ?? 0).toFixed(1)},${y(l).toFixed(1)}`);
    }
    return up.length ? `M${up.join('L')}L${down.join('L')}Z` : '';
  })();
  const xTicks = ticks(0, xHi, 10);
  const yTicks = ticks(yLo, yHi, 5);
  const name = attemptName(task);
  return (
    <figure className="report-print-chart" data-testid="print-trajectory" data-task-id={task.id} data-t-end={tEnd} data-duration={task.duration_s}>
      <figcaption>
        {name}, phase {task.phase_index + 1}: trajectory from {t0.toFixed(1)} s to {tEnd.toFixed(1)} s (task length{' '}
        {task.duration_s.toFixed(1)} s)
      </figcaption>
      <svg viewBox={`0 0 ${W} ${H}`} role="img" aria-label={`${name} trajectory, 0 to ${label(xHi)} seconds`}>
        <rect x={PAD.left} y={PAD.top} width={W - PAD.left - PAD.right} height={H - PAD.top - PAD.bottom} fill="none" stroke="#6b7280" strokeWidth="0.6" />
        {yTicks.map((v) => (
          <g key={`y${v}`}>
            <line x1={PAD.left} x2={W - PAD.right} y1={y(v)} y2={y(v)} stroke="#d1d5db" strokeWidth="0.5" />
            <text x={PAD.left - 4} y={y(v) + 3.5} textAnchor="end" fontSize="10">
              {label(v)}
            </text>
          </g>
        ))}
        {xTicks.map((v) => (
          <g key={`x${v}`}>
            <line x1={x(v)} x2={x(v)} y1={H - PAD.bottom} y2={H - PAD.bottom + 4} stroke="#374151" strokeWidth="0.6" />
            <text x={x(v)} y={H - PAD.bottom + 15} textAnchor="middle" fontSize="10" data-testid="print-x-tick">
              {label(v)}
            </text>
          </g>
        ))}
        <text x={(PAD.left + W - PAD.right) / 2} y={H - 3} textAnchor="middle" fontSize="10">
          Time (s)
        </text>
        <text x={11} y={(PAD.top + H - PAD.bottom) / 2} textAnchor="middle" fontSize="10" transform={`rotate(-90 11 ${(PAD.top + H - PAD.bottom) / 2})`}>
          Angle (°)
        </text>
        {band && <path d={band} fill="rgba(95, 107, 122, 0.22)" stroke="none" />}
        <path d={path(series.upper)} fill="none" stroke="#5f6b7a" strokeWidth="0.8" />
        <path d={path(series.lower)} fill="none" stroke="#5f6b7a" strokeWidth="0.8" />
        <path d={path(series.th1)} fill="none" stroke="#0a4f9e" strokeWidth="1.2" />
        <path d={path(series.th2)} fill="none" stroke="#b35900" strokeWidth="1.2" strokeDasharray="5 3" />
      </svg>
      <p className="report-print-chart__legend">
        Grey band: target band · solid blue: terminal 1 (left) · dashed orange: terminal 2 (right)
      </p>
    </figure>
  );
}
