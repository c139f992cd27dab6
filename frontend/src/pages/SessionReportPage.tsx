import { Fragment, useEffect, useState } from 'react';
import { Link, useParams } from 'react-router';

import { call, getSessionReport, getSubject, getTaskSamples, type SessionReport, type Subject, type TaskOut } from '../api/client';
import { ExportButtons } from '../components/ExportButtons';
import { DownloadError, downloadFile } from '../components/download';
import { Term } from '../components/Term';
import { fmt, fmtDateTime, fmtSigned } from '../components/charts/format';
import { TrajectoryChart, type Columns } from '../components/charts/TrajectoryChart';
import '../components/charts/charts.css';
import { DASHBOARD_METRICS, METRIC_CATALOGUE, PHASE_CHANGE_KEYS } from '../metricCatalogue.gen';
import { PrintTrajectory, attemptName, clock, mmss, timelineSentences } from './SessionReportPage.parts';
import './report.css';

const OVERVIEW_POINTS = 2000;
/** Enough points for a trajectory 17 cm wide on paper (min/max per bucket keeps the peaks). */
const PRINT_POINTS = 800;

const SIDE: Record<string, string> = { left: 'left', right: 'right', none: 'neither side' };

function subjectLine(subject: Subject | null): string {
  if (!subject) return '—';
  const parts: string[] = [];
  if (subject.year_of_birth) parts.push(`born ${subject.year_of_birth}`);
  if (subject.sex && subject.sex !== 'undisclosed') parts.push(subject.sex);
  if (subject.impaired_side) parts.push(`impaired side: ${SIDE[subject.impaired_side] ?? subject.impaired_side}`);
  if (subject.dominant_hand) parts.push(`dominant hand: ${subject.dominant_hand}`);
  if (subject.diagnosis) parts.push(`diagnosis: ${subject.diagnosis}`);
  if (subject.group_label) parts.push(`group: ${subject.group_label}`);
  return parts.length ? parts.join(' · ') : 'no further details recorded';
}

/** "Samples CSV" of one task: a real link (copyable, middle-click), fetched with the cookie on click. */
function SamplesLink({ task }: { task: TaskOut }) {
  const [error, setError] = useState<string | null>(null);
  const [busy, setBusy] = useState(false);
  if (task.sample_count < 1) return <span className="muted">no samples</span>;
  const href = `/api/v1/tasks/${encodeURIComponent(task.id)}/samples.csv`;
  return (
    <>
      <a
        href={href}
        download
        data-testid="samples-csv"
        aria-busy={busy || undefined}
        aria-label={`Samples CSV of ${attemptName(task)}, phase ${task.phase_index + 1}`}
        onClick={(e) => {
          e.preventDefault();
          if (busy) return;
          setBusy(true);
          setError(null);
          downloadFile(href, { fallbackName: `task-${task.id}.csv` })
            .catch((thrown: unknown) =>
              setError(thrown instanceof DownloadError ? thrown.message : 'The export could not be made: something went wrong in the browser.'),
            )
            .finally(() => setBusy(false));
        }}
      >
        {busy ? 'Samples CSV…' : 'Samples CSV'}
      </a>
      {error ? (
        <span className="report-row-error" role="alert">
          {' '}
          {error}
        </span>
      ) : null}
    </>
  );
}

/** /sessions/:id/report — phases, every attempt, trajectory replay, event timeline; prints as a document to file. */
export function SessionReportPage() {
  const { id = '' } = useParams();
  const [report, setReport] = useState<SessionReport | null>(null);
  const [subject, setSubject] = useState<Subject | null>(null);
  const [error, setError] = useState<string | null>(null);
  const [taskId, setTaskId] = useState<string | null>(null);
  const [zoom, setZoom] = useState<{ min: number; max: number } | null>(null);
  const [columns, setColumns] = useState<Columns | null>(null);
  const [samplesNote, setSamplesNote] = useState<string | null>(null);
  const [printColumns, setPrintColumns] = useState<Record<string, Columns>>({});
  const [printedAt, setPrintedAt] = useState(() => new Date());

  useEffect(() => {
    const stamp = () => setPrintedAt(new Date());
    window.addEventListener('beforeprint', stamp);
    return () => window.removeEventListener('beforeprint', stamp);
  }, []);

  useEffect(() => {
    let cancelled = false;
    void call(getSessionReport({ path: { session_id: id } })).then((r) => {
      if (cancelled) return;
      if (r.ok) {
        setReport(r.data);
        const first = r.data.phases.flatMap((p) => p.attempts).find((t) => t.kind === 'task' && t.sample_count > 1);
        setTaskId((current) => current ?? first?.id ?? null);
        void call(getSubject({ path: { subject_id: r.data.session.subject_id } })).then((s) => {
          if (!cancelled && s.ok) setSubject(s.data);
        });
      } else setError(r.error.status === 404 ? 'Session not found.' : r.error.message);
    });
    return () => {
      cancelled = true;
    };
  }, [id]);

  // The printed copy draws every recorded attempt in full: fetch each one's overview once.
  useEffect(() => {
    if (!report) return;
    let cancelled = false;
    const recorded = report.phases.flatMap((p) => p.attempts).filter((t) => t.sample_count > 1);
    for (const t of recorded) {
      void call(getTaskSamples({ path: { task_id: t.id }, query: { max_points: PRINT_POINTS } })).then((r) => {
        if (cancelled || !r.ok) return;
        const body = r.data as { columns?: Columns };
        if (body.columns) setPrintColumns((prev) => ({ ...prev, [t.id]: body.columns as Columns }));
      });
    }
    return () => {
      cancelled = true;
    };
  }, [report]);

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
  const attempts = report.phases.flatMap((p) => p.attempts);
  const selected = attempts.find((t) => t.id === taskId);
  const sessionDate = s.started_at ?? s.created_at;
  const sentences = timelineSentences(report);
  const recorded = attempts.filter((t) => t.sample_count > 1);
  const protocolName = typeof report.protocol.name === 'string' ? report.protocol.name : s.protocol_name;

  return (
    <section aria-labelledby="report-heading" data-testid="session-report" className="report">
      <div className="page-header">
        <div>
          <p className="breadcrumb no-print">
            <Link to="/subjects">Subjects</Link> <span aria-hidden="true">›</span> <Link to={`/subjects/${s.subject_id}`}>{report.subject_code}</Link>{' '}
            <span aria-hidden="true">›</span>
          </p>
          <h1 id="report-heading">
            Session report — {report.subject_code}, {fmtDateTime(sessionDate)}
          </h1>
        </div>
        <div className="report-actions no-print">
          <Link className="button" to={`/subjects/${s.subject_id}`} data-testid="report-subject-link">
            Subject page
          </Link>
          <Link className="button" to={`/console?subject=${s.subject_id}`} data-testid="report-console-link">
            Start another session
          </Link>
          <button type="button" className="button button--primary" data-testid="print-report" onClick={() => window.print()}>
            Print report
          </button>
        </div>
      </div>

      <dl className="report-facts" data-testid="report-facts">
        <div className="report-facts__wide">
          <dt>Subject</dt>
          <dd data-testid="report-subject">
            {report.subject_code} — {subjectLine(subject)}
          </dd>
        </div>
        <div>
          <dt>Session date</dt>
          <dd data-testid="report-date">{fmtDateTime(sessionDate)}</dd>
        </div>
        <div>
          <dt>Therapist</dt>
          <dd data-testid="report-therapist">{report.therapist ?? 'not recorded'}</dd>
        </div>
        <div>
          <dt>Protocol</dt>
          <dd data-testid="report-protocol">{protocolName}</dd>
        </div>
        <div>
          <dt>Status</dt>
          <dd>
            <span data-testid="report-status">{s.status}</span>
            {s.ended_at ? ` (ended ${fmtDateTime(s.ended_at)})` : ''}
          </dd>
        </div>
        <div>
          <dt>Session</dt>
          <dd>{s.id}</dd>
        </div>
        <div className="print-only">
          <dt>Printed</dt>
          <dd data-testid="report-printed">{fmtDateTime(printedAt.toISOString())}</dd>
        </div>
      </dl>
      {s.status === 'interrupted' || s.status_reason ? (
        <p className={s.status === 'interrupted' ? 'alert alert--error' : 'muted'} data-testid="report-status-reason">
          {s.status === 'interrupted'
            ? `Interrupted${s.interrupted_at ? ` at ${fmtDateTime(s.interrupted_at)}` : ''}: ${s.status_reason ?? 'the rig stopped reporting'}.`
            : `Ended: ${s.status_reason}.`}
        </p>
      ) : null}

      <div className="dash-section no-print">
        <h2>Download this session</h2>
        <ExportButtons scope={{ kind: 'session', id: s.id }} />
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
          <table className="table table--compact report-table" data-testid="attempt-table">
            <thead>
              <tr>
                <th scope="col">Attempt</th>
                <th scope="col">Result</th>
                {DASHBOARD_METRICS.map((k) => (
                  <th key={k} scope="col" className="num">
                    <Term id={k} withUnit />
                  </th>
                ))}
                <th scope="col" className="no-print">
                  Data
                </th>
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
                  {DASHBOARD_METRICS.map((k) =>
                    k === 'score' ? (
                      // A stopped attempt's score would grade a partial trace; the other
                      // measures stay, as a record of what happened before the stop.
                      <td key={k} className="num" data-testid="attempt-score">
                        {t.status === 'aborted' ? <span title="Stopped early: not scored">—</span> : fmt(t.metrics[k], METRIC_CATALOGUE[k].decimals)}
                      </td>
                    ) : (
                      <td key={k} className="num">
                        {fmt(t.metrics[k], METRIC_CATALOGUE[k].decimals)}
                      </td>
                    ),
                  )}
                  <td className="no-print report-row-actions">
                    <button
                      type="button"
                      className="button button--small"
                      data-testid="replay-button"
                      disabled={t.sample_count < 2}
                      aria-pressed={t.id === taskId}
                      onClick={() => {
                        setZoom(null);
                        setTaskId(t.id);
                      }}
                    >
                      Replay
                    </button>{' '}
                    <SamplesLink task={t} />
                  </td>
                </tr>
              ))}
            </tbody>
          </table>
          {p.effect ? (
            <p data-testid="phase-effect">
              First → last task (change):{' '}
              {PHASE_CHANGE_KEYS.map((k, i) => (
                <Fragment key={k}>
                  {i > 0 ? ', ' : ''}
                  <Term id={k} /> {fmt(p.effect?.first[k])} → {fmt(p.effect?.last[k])} ({fmtSigned(p.effect?.change[k])}) {METRIC_CATALOGUE[k].displayUnit}
                </Fragment>
              ))}
            </p>
          ) : (
            <p className="note">
              <Term id="phase_effect" />: {p.effect_note}
            </p>
          )}
        </div>
      ))}

      <div className="dash-section no-print" data-testid="replay-section">
        <h2>Trajectory {selected ? `— ${attemptName(selected)} (phase ${selected.phase_index + 1})` : ''}</h2>
        {columns && columns.t_s && columns.t_s.length > 0 ? (
          <>
            <TrajectoryChart columns={columns} onZoom={(r) => setZoom(r)} />
            <p className="muted" data-testid="samples-note">
              {samplesNote} Drag across the chart to zoom.{' '}
              {zoom && (
                <button type="button" className="button" data-testid="zoom-reset" onClick={() => setZoom(null)}>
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
        <h2>Events</h2>
        <ol className="report-timeline" data-testid="timeline">
          {sentences.map((item, i) => (
            <li key={i} className={`report-timeline__${item.kind}`} data-testid="timeline-item">
              <span className="report-timeline__time">
                {clock(item.at)} <span className="muted report-timeline__elapsed">({item.t_s < 0 ? `−${mmss(-item.t_s)}` : mmss(item.t_s)})</span>
              </span>{' '}
              {item.kind === 'fault' ? <span aria-hidden="true">⚠ </span> : null}
              {item.text}
            </li>
          ))}
          {sentences.length === 0 && <li className="note">No attempts recorded.</li>}
        </ol>
        <p className="muted report-timeline__note">
          Times: clock time<span className="no-print">, and in brackets minutes:seconds since the first task started</span>. A pause
          between tasks is not recorded; a pause during a task stops that task and is listed.
        </p>
      </div>

      <div className="print-only report-print-trajectories" data-testid="print-trajectories">
        <h2>Trajectories</h2>
        {recorded.length === 0 ? <p className="note">No recorded task.</p> : null}
        {recorded.map((t) => {
          const cols = printColumns[t.id];
          return cols ? <PrintTrajectory key={t.id} task={t} columns={cols} /> : null;
        })}
      </div>
    </section>
  );
}
