import { useEffect, useMemo, useState } from 'react';

import { call } from '../api/client';
import { getDifficultyHistory, resetDifficulty } from '../api/generated/sdk.gen';
import type { Difficulty, DifficultyHistory } from '../api/generated/types.gen';
import { ConfirmDialog } from '../components/ConfirmDialog';
import { DifficultyChart, phaseNames, sessionSeries, taskSeries } from '../components/charts/DifficultyChart';
import { fmt, fmtDate, fmtSigned } from '../components/charts/format';

const DIRECTION: Record<string, string> = { easier: 'Eased', harder: 'Harder', unchanged: 'Unchanged' };

export function difficultyText(d: Difficulty | null | undefined): string {
  if (!d) return '—';
  return `d ${fmt(d.band_width_deg, 1)}°, v ${fmt(d.speed_dps, 1)}°/s, peaks ${fmt((d.peak_scale ?? NaN) * 100, 0)}%`;
}

/**
 * Adaptive difficulty on the subject page: per task and per session beside the
 * score, where the next session starts, and the therapist's reset.
 */
export function SubjectDifficultyPanel({ subjectId }: { subjectId: number }) {
  const [data, setData] = useState<DifficultyHistory | null>(null);
  const [error, setError] = useState<string | null>(null);
  const [reload, setReload] = useState(0);
  const [confirming, setConfirming] = useState(false);
  const [phase, setPhase] = useState<string>('');

  useEffect(() => {
    let cancelled = false;
    void call(getDifficultyHistory({ path: { subject_id: subjectId } })).then((r) => {
      if (cancelled) return;
      if (r.ok) setData(r.data);
      else setError(r.error.message);
    });
    return () => {
      cancelled = true;
    };
  }, [subjectId, reload]);

  const names = useMemo(() => (data ? phaseNames(data) : []), [data]);
  const chosen = phase || names[0];
  const tasks = useMemo(() => (data && chosen ? taskSeries(data, chosen) : null), [data, chosen]);
  const sessions = useMemo(() => (data && chosen ? sessionSeries(data, chosen) : null), [data, chosen]);

  async function doReset() {
    setConfirming(false);
    const r = await call(resetDifficulty({ path: { subject_id: subjectId } }));
    if (r.ok) setReload((n) => n + 1);
    else setError(r.error.message);
  }

  if (error) return <p className="alert alert--error" role="alert">{error}</p>;
  if (!data) return <p role="status">Loading difficulty…</p>;
  const next = Object.entries(data.next_start);
  return (
    <div data-testid="difficulty-panel">
      <h2 id="difficulty-heading">Adaptive difficulty</h2>
      {data.tasks.length === 0 ? (
        <p data-testid="difficulty-empty">No adaptive sessions yet: every task ran as its protocol is written.</p>
      ) : (
        <>
          {names.length > 1 && (
            <label>
              Phase{' '}
              <select value={chosen} onChange={(e) => setPhase(e.target.value)} data-testid="difficulty-phase">
                {names.map((n) => (
                  <option key={n}>{n}</option>
                ))}
              </select>
            </label>
          )}
          {tasks && <DifficultyChart series={tasks} xLabel="Adaptive task (session·task)" title="Difficulty and score, task by task" testId="difficulty-task-chart" />}
          {sessions && sessions.x.length > 1 && <DifficultyChart series={sessions} xLabel="Session" title="Difficulty reached and mean score, session by session" testId="difficulty-session-chart" />}
          <table className="data-table" data-testid="difficulty-sessions">
            <caption>Per session ({chosen})</caption>
            <thead>
              <tr>
                <th scope="col">Session</th>
                <th scope="col">Start</th>
                <th scope="col">Reached</th>
                <th scope="col" className="num">Σ Δk</th>
                <th scope="col">Overall</th>
                <th scope="col" className="num">Mean score</th>
              </tr>
            </thead>
            <tbody>
              {data.sessions
                .filter((s) => s.phase_name === chosen)
                .map((s) => (
                  <tr key={`${s.session_id}-${s.phase_name}`}>
                    <td>
                      {s.session_number} ({fmtDate(s.session_date)})
                    </td>
                    <td>{difficultyText(s.start)}</td>
                    <td>{difficultyText(s.reached)}</td>
                    <td className="num">{fmtSigned(s.delta_k_sum, 3)}</td>
                    <td>{DIRECTION[s.direction] ?? s.direction}</td>
                    <td className="num">{fmt(s.mean_score, 1)}</td>
                  </tr>
                ))}
            </tbody>
          </table>
        </>
      )}
      <p data-testid="difficulty-next">
        Next session starts{' '}
        {next.length === 0
          ? 'as its protocol is written.'
          : next.map(([name, d]) => `${name}: ${difficultyText(d)}`).join('; ') + ' (within the new protocol’s bounds).'}
        {data.reset_at && ` Last reset ${fmtDate(data.reset_at)}.`}
      </p>
      {next.length > 0 && (
        <button type="button" className="button no-print" onClick={() => setConfirming(true)} data-testid="difficulty-reset">
          Reset difficulty
        </button>
      )}
      {confirming && (
        <ConfirmDialog title="Reset the adapted difficulty?" confirmLabel="Reset" onConfirm={() => void doReset()} onCancel={() => setConfirming(false)} testId="difficulty-reset-dialog" confirmTestId="difficulty-reset-confirm">
          The next session will start from its protocol as written, not from the difficulty reached so far. The sessions after it adapt again.
        </ConfirmDialog>
      )}
    </div>
  );
}
