import { useEffect, useMemo, useState, type ReactNode } from 'react';
import { Link, useParams, useSearchParams } from 'react-router';

import { call, getSubject, getSubjectProgress, type MetricInfo, type Subject, type SubjectProgress } from '../api/client';
import { listSubjectSessions } from '../api/generated/sdk.gen';
import type { SessionOut } from '../api/generated/types.gen';
import { fmt, fmtDate, fmtDateTime, fmtSigned } from '../components/charts/format';
import { metricTerm } from '../components/charts/metricLabel';
import { MetricTrendChart } from '../components/charts/MetricTrendChart';
import { TaskSeriesChart } from '../components/charts/TaskSeriesChart';
import '../components/charts/charts.css';
import { ExportButtons } from '../components/ExportButtons';
import { Term } from '../components/Term';
import { setSearchParam } from '../searchParams';
import { PHASE_CHANGE_KEYS } from '../metricCatalogue.gen';
import { AssessmentPanel } from './AssessmentPanel';
import { SubjectDifficultyPanel } from './SubjectDifficultyPanel';
import './subject.css';

const FILTERS = ['mode', 'direction', 'pattern'] as const;
const FILTER_LABELS: Record<(typeof FILTERS)[number], string> = { mode: 'Mode', direction: 'Control direction', pattern: 'Pattern' };
type PhaseValues = Record<string, number | null>;

/** Column headings of the [LI] Table VI measures (θ̄, θ_SD, ω_SD). */
function PhaseKeyHeaders() {
  return PHASE_CHANGE_KEYS.map((k) => (
    <th key={k} scope="col" className="num">
      <Term id={k} />
    </th>
  ));
}

/** "first → last (change)" per [LI] Table VI measure. */
function ChangeCells({ first, last, change }: { first: PhaseValues; last: PhaseValues; change: PhaseValues }) {
  return PHASE_CHANGE_KEYS.map((k) => (
    <td key={k} className="num">
      {fmt(first[k])} → {fmt(last[k])} ({fmtSigned(change[k])})
    </td>
  ));
}
const SEX_LABELS: Record<string, string> = { female: 'Female', male: 'Male', other: 'Other', undisclosed: 'Undisclosed' };
const SIDE_LABELS: Record<string, string> = { left: 'Left', right: 'Right', none: 'None' };
export const STATUS_LABELS: Record<string, string> = {
  scheduled: 'Not started',
  running: 'Running',
  paused: 'Paused',
  completed: 'Completed',
  aborted: 'Stopped early',
  interrupted: 'Interrupted',
};

/** "−10…80°" for a side's range of motion, or "not set". */
export function romRange(min: number | null | undefined, max: number | null | undefined): string {
  return min == null || max == null ? 'not set' : `${fmt(min, 0)}° to ${fmt(max, 0)}° (${fmt(max - min, 0)}° span)`;
}

/**
 * /subjects/:id — the subject's page: details, "Start a session", the sessions
 * (each opening its report), progress charts across sessions, clinical
 * assessments with the range-of-motion history, and exports.
 *
 * Four requests, all at once, none per session: the subject, its sessions, its
 * progress (every session and task value in one answer) and its assessments.
 */
export function SubjectDashboardPage() {
  const { id } = useParams();
  const subjectId = Number(id);
  const valid = Number.isInteger(subjectId) && subjectId >= 1;
  const [params, setParams] = useSearchParams();
  const filters = Object.fromEntries(FILTERS.map((f) => [f, params.get(f) ?? ''])) as Record<(typeof FILTERS)[number], string>;
  const [subject, setSubject] = useState<Subject | null>(null);
  const [sessions, setSessions] = useState<SessionOut[] | null>(null);
  const [data, setData] = useState<SubjectProgress | null>(null);
  const [error, setError] = useState<string | null>(valid ? null : 'Subject not found.');
  const [sessionId, setSessionId] = useState<string>('');
  const [taskMetric, setTaskMetric] = useState<string>('score');

  useEffect(() => {
    if (!valid) return;
    let cancelled = false;
    void call(getSubject({ path: { subject_id: subjectId } })).then((r) => {
      if (cancelled) return;
      if (r.ok) setSubject(r.data);
      else setError(r.error.status === 404 ? 'Subject not found.' : r.error.message);
    });
    return () => {
      cancelled = true;
    };
  }, [subjectId, valid]);

  // The session list and the assessments wait for the progress answer, so the charts'
  // request has the server to itself (the page's charts must be up within 500 ms).
  const progressArrived = data !== null;
  useEffect(() => {
    if (!valid || !progressArrived) return;
    let cancelled = false;
    void call(listSubjectSessions({ path: { subject_id: subjectId } })).then((r) => {
      if (!cancelled && r.ok) setSessions(r.data);
    });
    return () => {
      cancelled = true;
    };
  }, [subjectId, valid, progressArrived]);

  useEffect(() => {
    if (!valid) return;
    let cancelled = false;
    void call(
      getSubjectProgress({
        path: { subject_id: subjectId },
        query: { mode: filters.mode || undefined, direction: filters.direction || undefined, pattern: filters.pattern || undefined },
      }),
    ).then((result) => {
      if (cancelled) return;
      if (result.ok) setData(result.data);
      else setError(result.error.status === 404 ? 'Subject not found.' : result.error.message);
    });
    return () => {
      cancelled = true;
    };
  }, [subjectId, valid, filters.mode, filters.direction, filters.pattern]);

  function setFilter(name: string, value: string) {
    setSearchParam(setParams, name, value);
  }

  if (error) {
    return (
      <section>
        <p className="alert alert--error" role="alert" data-testid="progress-error">
          {error}
        </p>
        <Link to="/subjects">Back to subjects</Link>
      </section>
    );
  }
  // The charts need only the progress answer: draw them as soon as it is here.
  const code = subject?.code ?? data?.subject_code;
  if (!code) return <p className="page-status" role="status">Loading…</p>;

  return (
    <section className="subject-page" aria-labelledby="subject-heading" data-testid="subject-page">
      <div className="page-header">
        <div>
          <p className="breadcrumb">
            <Link to="/subjects">Subjects</Link> <span aria-hidden="true">›</span>
          </p>
          <h1 id="subject-heading" data-testid="subject-heading">
            {code}
            {subject?.archived_at && <span className="badge badge--archived subject-page__badge">Archived</span>}
          </h1>
        </div>
        <div className="subject-page__actions no-print">
          <Link className="button" to={`/subjects/${subjectId}/edit`} data-testid="edit-subject">
            Edit details
          </Link>
          {!subject?.archived_at && (
            <Link className="button button--primary" to={`/console?subject=${subjectId}`} data-testid="start-session">
              Start a session
            </Link>
          )}
        </div>
      </div>

      <div className="subject-top">
        {subject ? <SubjectDetails subject={subject} /> : <p role="status">Loading details…</p>}
        <SessionTable sessions={sessions} progress={data} />
      </div>

      <section className="dash-section subject-exports no-print" aria-labelledby="exports-heading" data-testid="subject-exports">
        <h2 id="exports-heading">Export data</h2>
        <ExportButtons scope={{ kind: 'subject', id: subjectId, code }} />
      </section>

      {data ? <Progress data={data} filters={filters} setFilter={setFilter} sessionId={sessionId} setSessionId={setSessionId} taskMetric={taskMetric} setTaskMetric={setTaskMetric} /> : <p role="status">Loading progress…</p>}

      {/* Adaptive difficulty (SPEC §8): its own request, its own panel (SubjectDifficultyPanel.tsx). */}
      <section className="dash-section" aria-labelledby="difficulty-heading" data-testid="subject-difficulty">
        <SubjectDifficultyPanel subjectId={subjectId} />
      </section>

      <section className="dash-section" aria-label="Clinical assessments">
        {progressArrived ? <AssessmentPanel subjectId={subjectId} /> : <p role="status">Loading assessments…</p>}
      </section>
    </section>
  );
}

function Detail({ label, children, testId }: { label: string; children: ReactNode; testId?: string }) {
  return (
    <div className="subject-details__item">
      <dt>{label}</dt>
      <dd data-testid={testId}>{children}</dd>
    </div>
  );
}

function SubjectDetails({ subject }: { subject: Subject }) {
  return (
    <section className="subject-details card" aria-labelledby="details-heading" data-testid="subject-details">
      <h2 id="details-heading">Details</h2>
      <dl>
        <Detail label="Group">{subject.group_label ?? '—'}</Detail>
        <Detail label="Year of birth">{subject.year_of_birth ?? '—'}</Detail>
        <Detail label="Sex">{subject.sex ? SEX_LABELS[subject.sex] : '—'}</Detail>
        <Detail label="Impaired side">{subject.impaired_side ? SIDE_LABELS[subject.impaired_side] : '—'}</Detail>
        <Detail label="Range of motion, left" testId="detail-rom-left">
          {romRange(subject.rom_left_min_deg, subject.rom_left_max_deg)}
        </Detail>
        <Detail label="Range of motion, right" testId="detail-rom-right">
          {romRange(subject.rom_right_min_deg, subject.rom_right_max_deg)}
        </Detail>
      </dl>
    </section>
  );
}

function SessionTable({ sessions, progress }: { sessions: SessionOut[] | null; progress: SubjectProgress | null }) {
  const numbers = useMemo(() => new Map((progress?.sessions ?? []).map((s) => [s.session_id, s.session_number])), [progress]);
  const rows = useMemo(() => [...(sessions ?? [])].sort((a, b) => b.created_at.localeCompare(a.created_at)), [sessions]);
  return (
    <section className="subject-sessions" aria-labelledby="sessions-heading">
      <h2 id="sessions-heading">Sessions</h2>
      {sessions && rows.length > 0 && (
        <p className="muted subject-sessions__count" data-testid="session-count">
          {rows.length} session{rows.length === 1 ? '' : 's'}, newest first
        </p>
      )}
      <div className="table-scroll">
        <table className="table table--compact" data-testid="session-table" aria-busy={sessions === null}>
          <thead>
            <tr>
              <th scope="col">Date</th>
              <th scope="col">Protocol</th>
              <th scope="col">Status</th>
              <th scope="col" className="num">Tasks</th>
              <th scope="col" className="num">
                Mean score
              </th>
              <th scope="col">
                <span className="visually-hidden">Report</span>
              </th>
            </tr>
          </thead>
          <tbody>
            {rows.map((s) => (
              <tr key={s.id} data-testid="session-row">
                <td>
                  <Link to={`/sessions/${s.id}/report`} data-testid="session-report-link">
                    {fmtDateTime(s.started_at ?? s.created_at)}
                  </Link>
                  {numbers.has(s.id) && <span className="muted"> · #{numbers.get(s.id)}</span>}
                </td>
                <td>{s.protocol_name}</td>
                <td>{STATUS_LABELS[s.status] ?? s.status}</td>
                <td className="num">{s.task_count}</td>
                <td className="num">{fmt(s.mean_score, 1)}</td>
                <td>
                  <Link to={`/sessions/${s.id}/report`} aria-label={`Report of the session on ${fmtDate(s.started_at ?? s.created_at)}`}>
                    Report
                  </Link>
                </td>
              </tr>
            ))}
            {sessions && rows.length === 0 && (
              <tr>
                <td colSpan={6} className="table__empty">
                  No sessions yet. “Start a session” opens the console with this subject chosen.
                </td>
              </tr>
            )}
          </tbody>
        </table>
      </div>
    </section>
  );
}

interface ProgressProps {
  data: SubjectProgress;
  filters: Record<(typeof FILTERS)[number], string>;
  setFilter: (name: string, value: string) => void;
  sessionId: string;
  setSessionId: (id: string) => void;
  taskMetric: string;
  setTaskMetric: (key: string) => void;
}

function Progress({ data, filters, setFilter, sessionId, setSessionId, taskMetric, setTaskMetric }: ProgressProps) {
  const trends = useMemo(() => new Map((data.trends ?? []).map((t) => [t.metric, t])), [data]);
  const selectedSession = data.sessions.find((s) => s.session_id === sessionId) ?? data.sessions[data.sessions.length - 1];
  const sessionTasks = useMemo(
    () => (selectedSession ? data.tasks.filter((t) => t.session_id === selectedSession.session_id) : []),
    [data, selectedSession],
  );
  const metricInfo: MetricInfo | undefined = data.metrics.find((m) => m.key === taskMetric) ?? data.metrics[0];

  return (
    <>
      <section className="dash-section" aria-labelledby="progress-heading">
        <h2 id="progress-heading">Progress across sessions</h2>
        <form className="filters no-print" aria-label="Filters" onSubmit={(e) => e.preventDefault()}>
          {FILTERS.map((name) => (
            <label key={name}>
              {FILTER_LABELS[name]}
              <select data-testid={`filter-${name}`} value={filters[name]} onChange={(e) => setFilter(name, e.target.value)}>
                <option value="">All</option>
                {(data.available[name] ?? []).map((v) => (
                  <option key={v} value={v}>
                    {v}
                  </option>
                ))}
              </select>
            </label>
          ))}
        </form>
        <p className="muted">{data.definition}</p>
        {data.note && (
          <p className="alert" role="status" data-testid="progress-note">
            {data.note}
          </p>
        )}
        {data.sessions.length > 0 && (
          <div className="subject-charts" data-testid="trend-charts">
            {data.metrics.map((m) => (
              <MetricTrendChart key={m.key} metric={m} sessions={data.sessions} trend={trends.get(m.key)} />
            ))}
          </div>
        )}
      </section>

      <section className="dash-section" aria-labelledby="trend-heading">
        <h2 id="trend-heading">
          <Term id="trend_fit" />
        </h2>
        <div className="table-scroll">
          <table className="table table--compact" data-testid="trend-table">
            <thead>
              <tr>
                <th scope="col">Measure</th>
                <th scope="col">Better when</th>
                <th scope="col" className="num">Sessions</th>
                <th scope="col" className="num">Change per session</th>
                <th scope="col" className="num">Trend at first session</th>
                <th scope="col" className="num">Trend at last session</th>
                <th scope="col" className="num">
                  <Term id="relative_improvement_pct" withUnit />
                </th>
                <th scope="col">Note</th>
              </tr>
            </thead>
            <tbody>
              {data.metrics.map((m) => {
                const t = trends.get(m.key);
                return (
                  <tr key={m.key} data-testid={`trend-row-${m.key}`}>
                    <th scope="row">{metricTerm(m)}</th>
                    <td>{m.better}</td>
                    <td className="num">{t?.n_sessions ?? 0}</td>
                    <td className="num">{fmtSigned(t?.slope, 3)}</td>
                    <td className="num">{fmt(t?.fitted_first)}</td>
                    <td className="num">{fmt(t?.fitted_last)}</td>
                    <td className="num" data-testid={`improvement-${m.key}`}>
                      {fmtSigned(t?.relative_improvement_pct, 1)}
                    </td>
                    <td className="note">{t?.note ?? ''}</td>
                  </tr>
                );
              })}
            </tbody>
          </table>
        </div>
      </section>

      <div className="subject-pair">
        {selectedSession && metricInfo && (
          <section className="dash-section" aria-labelledby="within-heading">
            <h2 id="within-heading">Within one session</h2>
            <div className="filters no-print">
              <label>
                Session
                <select data-testid="session-select" value={selectedSession.session_id} onChange={(e) => setSessionId(e.target.value)}>
                  {data.sessions.map((s) => (
                    <option key={s.session_id} value={s.session_id}>
                      #{s.session_number} — {fmtDate(s.started_at ?? s.created_at)}
                    </option>
                  ))}
                </select>
              </label>
              <label>
                Measure
                <select data-testid="task-metric-select" value={metricInfo.key} onChange={(e) => setTaskMetric(e.target.value)}>
                  {data.metrics.map((m) => (
                    <option key={m.key} value={m.key}>
                      {m.label}
                    </option>
                  ))}
                </select>
              </label>
            </div>
            <TaskSeriesChart
              metric={metricInfo}
              tasks={sessionTasks}
              title={
                <>
                  {metricTerm(metricInfo)}, session #{selectedSession.session_number}
                </>
              }
            />
          </section>
        )}

        <section className="dash-section" aria-labelledby="phase-heading">
          <h2 id="phase-heading">
            <Term id="phase_effect" />
          </h2>
          {data.phase_effects.length === 0 ? (
            <p className="note">No phase has both a completed first and last task yet.</p>
          ) : (
            <>
              <div className="table-scroll">
                <table className="table table--compact" data-testid="phase-summary-table">
                  <caption className="muted subject-caption">
                    First task → last task (change), mean over the phases of each kind; for these error measures a negative change is an improvement.
                  </caption>
                  <thead>
                    <tr>
                      <th scope="col">Phases</th>
                      <th scope="col">Mode</th>
                      <PhaseKeyHeaders />
                    </tr>
                  </thead>
                  <tbody>
                    {data.phase_summary.map((s) => (
                      <tr key={`sum-${s.mode}-${s.direction}-${s.pattern}`}>
                        <th scope="row">Mean of {s.n}</th>
                        <td>
                          {s.mode}, {s.direction}, {s.pattern}
                        </td>
                        <ChangeCells first={s.first_mean} last={s.last_mean} change={s.change_mean} />
                      </tr>
                    ))}
                  </tbody>
                </table>
              </div>
              <details className="subject-details-toggle" data-testid="phase-details">
                <summary>Every phase, session by session ({data.phase_effects.length})</summary>
                <div className="table-scroll">
                  <table className="table table--compact" data-testid="phase-table">
                    <thead>
                      <tr>
                        <th scope="col">Session</th>
                        <th scope="col">Phase</th>
                        <th scope="col">Mode</th>
                        <PhaseKeyHeaders />
                      </tr>
                    </thead>
                    <tbody>
                  {data.phase_effects.map((e) => (
                    <tr key={`${e.session_id}-${e.phase_index}`}>
                      <td>
                        <Link to={`/sessions/${e.session_id}/report`}>#{e.session_number}</Link>
                      </td>
                      <td>{e.phase_index + 1}</td>
                      <td>
                        {e.mode}, {e.direction}, {e.pattern}
                      </td>
                      <ChangeCells first={e.first} last={e.last} change={e.change} />
                    </tr>
                  ))}
                    </tbody>
                  </table>
                </div>
              </details>
            </>
          )}
        </section>
      </div>
    </>
  );
}
