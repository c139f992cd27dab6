import { useEffect, useState } from 'react';
import { Link, useParams } from 'react-router';

import { call, getSessionReport, getTaskSamples, type SessionReport, type TaskOut } from '../api/client';
import { fmt, fmtDateTime, fmtSigned } from '../components/charts/format';
import { TrajectoryChart, type Columns } from '../components/charts/TrajectoryChart';
import '../components/charts/charts.css';

const OVERVIEW_POINTS = 2000;

function attemptName(t: TaskOut): string {
  return `${t.kind === 'practice' ? 'Practice' : 'Task'} ${t.task_index + 1}${t.attempt > 1 ? ` · attempt ${t.attempt}` : ''}`;
}

function mmss(seconds: number): string {
  const s = Math.max(0, Math.round(seconds));
  return `${Math.floor(s / 60)}:${String(s % 60).padStart(2, '0')}`;
}

/** /sessions/:id/report — phases, every attempt, trajectory replay, fault/event timeline; prints cleanly. */
export function SessionReportPage() {
  const { id = '' } = useParams();
  const [report, setReport] = useState<SessionReport | null>(null);
  const [error, setError] = useState<string | null>(null);
  const [taskId, setTaskId] = useState<string | null>(null);
  const [zoom, setZoom] = useState<{ min: number; max: number } | null>(null);
  const [columns, setColumns] = useState<Columns | null>(null);
  const [samplesNote, setSamplesNote] = useState<string | null>(null);

  useEffect(() => {
    let cancelled = false;
    void call(getSessionReport({ path: { session_id: id } })).then((r) => {
      if (cancelled) return;
      if (r.ok) {
        setReport(r.data);
        const first = r.data.phases.flatMap((p) => p.attempts).find((t) => t.kind === 'task' && t.sample_count > 1);
        setTaskId((current) => current ?? first?.id ?? null);
      } else setError(r.error.status === 404 ? 'Session not found.' : r.error.message);
    });
    return () => {
      cancelled = true;
    };
  }, [id]);

  useEffect(() => {
    if (!taskId) return;
    let cancelled = false;
    setSamplesNote(null);
    // Overview downsampled on the server (min/max per bucket); a zoomed window at full rate.
    const query = zoom ? { start_s: Math.max(0, zoom.min), end_s: Math.max(0, zoom.max) } : { max_points: OVERVIEW_POINTS };
    void call(getTaskSamples({ path: { task_id: taskId }, query })).then((r) => {
      if (cancelled) return;
      if (r.ok) {
        const body = r.data as { columns?: Columns; n?: number };
        setColumns(body.columns ?? null);
        setSamplesNote(zoom ? `Zoomed ${fmt(zoom.min, 1)}–${fmt(zoom.max, 1)} s at full resolution (${body.n ?? 0} samples).` : `Overview: ${body.n ?? 0} points (downsampled).`);
      } else {
        setColumns(null);
        setSamplesNote(r.error.message);
      }
    });
    return () => {
      cancelled = true;
    };
  }, [taskId, zoom]);

  if (error)
    return (
      <section>
        <p className="alert alert--error" role="alert" data-testid="report-error">
          {error}
        </p>
      </section>
    );
  if (!report) return <p className="page-status" role="status">Loading…</p>;
  const s = report.session;
  const sm = report.summary;
  const selected = report.phases.flatMap((p) => p.attempts).find((t) => t.id === taskId);

  return (
    <section aria-labelledby="report-heading" data-testid="session-report" className="report">
      <div className="page-header">
        <div>
          <p className="breadcrumb no-print">
            <Link to="/subjects">Subjects</Link> <span aria-hidden="true">›</span> <Link to={`/subjects/${s.subject_id}/progress`}>{report.subject_code}</Link>{' '}
            <span aria-hidden="true">›</span>
          </p>
          <h1 id="report-heading">
            Session report — {report.subject_code}, {fmtDateTime(s.started_at ?? s.created_at)}
          </h1>
          <p className="muted">
            Protocol {s.protocol_name} · status <span data-testid="report-status">{s.status}</span> · session {s.id.slice(0, 8)}
          </p>
          {s.status === 'interrupted' || s.status_reason ? (
            <p className={s.status === 'interrupted' ? 'alert alert--error' : 'muted'} data-testid="report-status-reason">
              {s.status === 'interrupted'
                ? `Interrupted${s.interrupted_at ? ` at ${fmtDateTime(s.interrupted_at)}` : ''}: ${s.status_reason ?? 'the rig stopped reporting'}.`
                : `Ended: ${s.status_reason}.`}
            </p>
          ) : null}
        </div>
        <button type="button" className="button no-print" data-testid="print-report" onClick={() => window.print()}>
          Print / PDF
        </button>
      </div>

      <ul className="summary-list" data-testid="report-summary">
        <li>
          <strong>{fmt(sm.mean_score, 1)}</strong> mean score
        </li>
        <li>
          <strong>{sm.n_passed}</strong> passed
        </li>
        <li>
          <strong>{sm.n_failed}</strong> below 60
        </li>
        <li>
          <strong>{sm.n_aborted}</strong> aborted
        </li>
        <li>
          <strong>{sm.n_practice}</strong> practice runs
        </li>
        <li>
          <strong>{mmss(sm.duration_s)}</strong> task time
        </li>
      </ul>

      {report.phases.map((p) => (
        <div className="dash-section report-phase" key={p.phase_index}>
          <h2>
            Phase {p.phase_index + 1}: {p.name}
          </h2>
          <p className="muted">
            {p.mode}, {p.direction}, {p.pattern} · {p.task_count} tasks planned
          </p>
          <table className="table table--compact" data-testid="attempt-table">
            <thead>
              <tr>
                <th scope="col">Attempt</th>
                <th scope="col">Result</th>
                <th scope="col" className="num">Score</th>
                <th scope="col" className="num">θ̄ (°)</th>
                <th scope="col" className="num">θ_SD (°)</th>
                <th scope="col" className="num">ω_SD (°/s)</th>
                <th scope="col" className="num">ROM (°)</th>
                <th scope="col" className="num">Travel (°)</th>
                <th scope="col" className="num">EI</th>
                <th scope="col" className="no-print">Replay</th>
              </tr>
            </thead>
            <tbody>
              {p.attempts.map((t) => (
                <tr key={t.id} data-testid="attempt-row" aria-current={t.id === taskId ? 'true' : undefined}>
                  <th scope="row">{attemptName(t)}</th>
                  <td>
                    {t.status === 'aborted' ? (
                      <span className="fail">✕ aborted{t.fault_reason ? `: ${t.fault_reason}` : ''}</span>
                    ) : t.kind === 'practice' ? (
                      <span className="muted">practice</span>
                    ) : t.passed ? (
                      <span className="pass">✓ pass</span>
                    ) : t.passed === false ? (
                      <span className="fail">✕ below 60</span>
                    ) : (
                      <span className="note">{t.metrics_error ?? 'not scored'}</span>
                    )}
                  </td>
                  <td className="num">{fmt(t.metrics.score, 1)}</td>
                  <td className="num">{fmt(t.metrics.theta_bar_deg)}</td>
                  <td className="num">{fmt(t.metrics.theta_sd_deg)}</td>
                  <td className="num">{fmt(t.metrics.omega_sd_dps)}</td>
                  <td className="num">{fmt(t.metrics.rom_deg, 1)}</td>
                  <td className="num">{fmt(t.metrics.travel_deg, 0)}</td>
                  <td className="num">{fmt(t.metrics.efficiency_index, 3)}</td>
                  <td className="no-print">
                    <button
                      type="button"
                      className="button"
                      data-testid="replay-button"
                      disabled={t.sample_count < 2}
                      onClick={() => {
                        setZoom(null);
                        setTaskId(t.id);
                      }}
                    >
                      Replay
                    </button>
                  </td>
                </tr>
              ))}
            </tbody>
          </table>
          {p.effect ? (
            <p data-testid="phase-effect">
              First → last task (change): θ̄ {fmt(p.effect.first.theta_bar_deg)} → {fmt(p.effect.last.theta_bar_deg)} ({fmtSigned(p.effect.change.theta_bar_deg)}) °, θ_SD{' '}
              {fmt(p.effect.first.theta_sd_deg)} → {fmt(p.effect.last.theta_sd_deg)} ({fmtSigned(p.effect.change.theta_sd_deg)}) °, ω_SD {fmt(p.effect.first.omega_sd_dps)} →{' '}
              {fmt(p.effect.last.omega_sd_dps)} ({fmtSigned(p.effect.change.omega_sd_dps)}) °/s
            </p>
          ) : (
            <p className="note">Phase effect: {p.effect_note}</p>
          )}
        </div>
      ))}

      <div className="dash-section">
        <h2>Trajectory {selected ? `— ${attemptName(selected)} (phase ${selected.phase_index + 1})` : ''}</h2>
        {columns && columns.t_s && columns.t_s.length > 0 ? (
          <>
            <TrajectoryChart columns={columns} onZoom={(r) => setZoom(r)} />
            <p className="muted" data-testid="samples-note">
              {samplesNote} <span className="no-print">Drag across the chart to zoom.</span>{' '}
              {zoom && (
                <button type="button" className="button no-print" data-testid="zoom-reset" onClick={() => setZoom(null)}>
                  Reset zoom
                </button>
              )}
            </p>
          </>
        ) : (
          <p className="note" data-testid="samples-note">
            {taskId ? samplesNote ?? 'Loading samples…' : 'No recorded task to replay.'}
          </p>
        )}
      </div>

      <div className="dash-section">
        <h2>Faults and events</h2>
        <ol className="timeline" data-testid="timeline">
          {report.timeline.map((item, i) => (
            <li key={i} className={`timeline__${item.kind}`}>
              <span className="timeline__time">{mmss(item.t_session_s)}</span> {item.kind === 'fault' ? '⚠ ' : ''}
              {report.phases.length > 1 ? `Phase ${item.phase_index + 1} · ` : ''}
              {item.label}
            </li>
          ))}
          {report.timeline.length === 0 && <li className="note">No attempts recorded.</li>}
        </ol>
      </div>
    </section>
  );
}
