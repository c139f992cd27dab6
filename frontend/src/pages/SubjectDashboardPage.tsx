import { useEffect, useMemo, useState } from 'react';
import { Link, useParams, useSearchParams } from 'react-router';

import { call, getSubjectProgress, type SubjectProgress } from '../api/client';
import { fmt, fmtDate, fmtSigned } from '../components/charts/format';
import { MetricTrendChart } from '../components/charts/MetricTrendChart';
import { TaskSeriesChart } from '../components/charts/TaskSeriesChart';
import '../components/charts/charts.css';
import { AssessmentPanel } from './AssessmentPanel';

const FILTERS = ['mode', 'direction', 'pattern'] as const;
const PHASE_KEYS = ['theta_bar_deg', 'theta_sd_deg', 'omega_sd_dps'] as const;
const PHASE_LABELS: Record<string, string> = { theta_bar_deg: 'θ̄ (°)', theta_sd_deg: 'θ_SD (°)', omega_sd_dps: 'ω_SD (°/s)' };

/** /subjects/:id/progress — trends across sessions and tasks, phase effects, assessments. */
export function SubjectDashboardPage() {
  const { id } = useParams();
  const subjectId = Number(id);
  const [params, setParams] = useSearchParams();
  const filters = Object.fromEntries(FILTERS.map((f) => [f, params.get(f) ?? ''])) as Record<(typeof FILTERS)[number], string>;
  const [data, setData] = useState<SubjectProgress | null>(null);
  const [error, setError] = useState<string | null>(null);
  const [sessionId, setSessionId] = useState<string>('');
  const [taskMetric, setTaskMetric] = useState<string>('score');

  useEffect(() => {
    if (!Number.isInteger(subjectId) || subjectId < 1) {
      setError('Subject not found.');
      return;
    }
    let cancelled = false;
    void call(
      getSubjectProgress({
        path: { subject_id: subjectId },
        query: { mode: filters.mode || undefined, direction: filters.direction || undefined, pattern: filters.pattern || undefined },
      }),
    ).then((result) => {
      if (cancelled) return;
      if (result.ok) {
        setData(result.data);
        setError(null);
      } else {
        setError(result.error.status === 404 ? 'Subject not found.' : result.error.message);
      }
    });
    return () => {
      cancelled = true;
    };
  }, [subjectId, filters.mode, filters.direction, filters.pattern]);

  const trends = useMemo(() => new Map((data?.trends ?? []).map((t) => [t.metric, t])), [data]);
  const selectedSession = data?.sessions.find((s) => s.session_id === sessionId) ?? data?.sessions[data.sessions.length - 1];
  const sessionTasks = useMemo(
    () => (data && selectedSession ? data.tasks.filter((t) => t.session_id === selectedSession.session_id) : []),
    [data, selectedSession],
  );
  const metricInfo = data?.metrics.find((m) => m.key === taskMetric) ?? data?.metrics[0];

  function setFilter(name: string, value: string) {
    setParams((prev) => {
      const next = new URLSearchParams(prev);
      if (value) next.set(name, value);
      else next.delete(name);
      return next;
    });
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
  if (!data) return <p className="page-status" role="status">Loading…</p>;

  return (
    <section aria-labelledby="progress-heading">
      <div className="page-header">
        <div>
          <p className="breadcrumb">
            <Link to="/subjects">Subjects</Link> <span aria-hidden="true">›</span>{' '}
            <Link to={`/subjects/${data.subject_id}`}>{data.subject_code}</Link> <span aria-hidden="true">›</span>
          </p>
          <h1 id="progress-heading">Progress of {data.subject_code}</h1>
        </div>
      </div>

      <form className="filters no-print" aria-label="Filters" onSubmit={(e) => e.preventDefault()}>
        {FILTERS.map((name) => (
          <label key={name}>
            {name === 'mode' ? 'Mode' : name === 'direction' ? 'Control direction' : 'Pattern'}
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

      <div className="dash-layout">
        <div>
          {data.sessions.length > 0 && (
            <div className="dash-section">
              <h2>Across sessions</h2>
              <div className="chart-grid" data-testid="trend-charts">
                {data.metrics.map((m) => (
                  <MetricTrendChart key={m.key} metric={m} sessions={data.sessions} trend={trends.get(m.key)} />
                ))}
              </div>
            </div>
          )}

          <div className="dash-section">
            <h2>First-order fit and relative improvement ([KIM] Eq. 15)</h2>
            <table className="table table--compact" data-testid="trend-table">
              <thead>
                <tr>
                  <th scope="col">Metric</th>
                  <th scope="col">Better</th>
                  <th scope="col" className="num">Sessions</th>
                  <th scope="col" className="num">Slope / session</th>
                  <th scope="col" className="num">X̂(1)</th>
                  <th scope="col" className="num">X̂(S)</th>
                  <th scope="col" className="num">I (%)</th>
                  <th scope="col">Note</th>
                </tr>
              </thead>
              <tbody>
                {data.metrics.map((m) => {
                  const t = trends.get(m.key);
                  return (
                    <tr key={m.key} data-testid={`trend-row-${m.key}`}>
                      <th scope="row">{m.label}</th>
                      <td>{m.better}</td>
                      <td className="num">{t?.n_sessions ?? 0}</td>
                      <td className="num">{fmtSigned(t?.slope, 3)}</td>
                      <td className="num">{fmt(t?.fitted_first)}</td>
                      <td className="num">{fmt(t?.fitted_last)}</td>
                      <td className="num" data-testid={`improvement-${m.key}`}>{fmtSigned(t?.relative_improvement_pct, 1)}</td>
                      <td className="note">{t?.note ?? ''}</td>
                    </tr>
                  );
                })}
              </tbody>
            </table>
          </div>

          {selectedSession && metricInfo && (
            <div className="dash-section">
              <h2>Within a session</h2>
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
                  Metric
                  <select value={metricInfo.key} onChange={(e) => setTaskMetric(e.target.value)}>
                    {data.metrics.map((m) => (
                      <option key={m.key} value={m.key}>
                        {m.label}
                      </option>
                    ))}
                  </select>
                </label>
              </div>
              <TaskSeriesChart metric={metricInfo} tasks={sessionTasks} title={`${metricInfo.label}, session #${selectedSession.session_number}`} />
            </div>
          )}

          <div className="dash-section">
            <h2>First vs last task per phase ([LI] Table VI)</h2>
            {data.phase_effects.length === 0 ? (
              <p className="note">No phase has both a completed first and last task yet.</p>
            ) : (
              <table className="table table--compact" data-testid="phase-table">
                <thead>
                  <tr>
                    <th scope="col">Session</th>
                    <th scope="col">Phase</th>
                    <th scope="col">Mode</th>
                    {PHASE_KEYS.map((k) => (
                      <th key={k} scope="col" className="num">
                        {PHASE_LABELS[k]} first → last (change)
                      </th>
                    ))}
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
                      {PHASE_KEYS.map((k) => (
                        <td key={k} className="num">
                          {fmt(e.first[k])} → {fmt(e.last[k])} ({fmtSigned(e.change[k])})
                        </td>
                      ))}
                    </tr>
                  ))}
                  {data.phase_summary.map((s) => (
                    <tr key={`sum-${s.mode}-${s.direction}-${s.pattern}`} className="row--summary">
                      <th scope="row" colSpan={2}>
                        Mean of {s.n}
                      </th>
                      <td>
                        {s.mode}, {s.direction}, {s.pattern}
                      </td>
                      {PHASE_KEYS.map((k) => (
                        <td key={k} className="num">
                          {fmt(s.first_mean[k])} → {fmt(s.last_mean[k])} ({fmtSigned(s.change_mean[k])})
                        </td>
                      ))}
                    </tr>
                  ))}
                </tbody>
              </table>
            )}
          </div>

          <div className="dash-section">
            <h2>Sessions</h2>
            <table className="table table--compact" data-testid="session-table">
              <thead>
                <tr>
                  <th scope="col">#</th>
                  <th scope="col">Date</th>
                  <th scope="col">Protocol</th>
                  <th scope="col" className="num">Tasks</th>
                  <th scope="col" className="num">Mean score</th>
                  <th scope="col">Report</th>
                </tr>
              </thead>
              <tbody>
                {data.sessions.map((s) => (
                  <tr key={s.session_id}>
                    <td>{s.session_number}</td>
                    <td>{fmtDate(s.started_at ?? s.created_at)}</td>
                    <td>{s.protocol_name}</td>
                    <td className="num">{s.n_tasks}</td>
                    <td className="num">{fmt(s.values.score, 1)}</td>
                    <td>
                      <Link to={`/sessions/${s.session_id}/report`} data-testid="session-report-link">
                        Open report
                      </Link>
                    </td>
                  </tr>
                ))}
                {data.sessions.length === 0 && (
                  <tr>
                    <td colSpan={6} className="table__empty">
                      No sessions with completed tasks.
                    </td>
                  </tr>
                )}
              </tbody>
            </table>
          </div>
        </div>
        <aside className="dash-aside" aria-label="Assessments">
          <AssessmentPanel subjectId={data.subject_id} />
        </aside>
      </div>
    </section>
  );
}
