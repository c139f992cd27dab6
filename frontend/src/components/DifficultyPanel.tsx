import type { Difficulty, DifficultyMessage, ProtocolStatus } from '../live/protocol';
import './DifficultyPanel.css';

/** d, v and s as the therapist reads them: degrees, degrees per second, a scale factor. */
export function difficultyText(d: Difficulty): string {
  return `band ${d.band_width_deg.toFixed(1)}°, speed ${d.speed_dps.toFixed(1)}°/s, peaks ×${d.peak_scale.toFixed(2)}`;
}

const DIRECTION_WORDS: Record<DifficultyMessage['direction'], string> = {
  harder: 'harder',
  easier: 'easier',
  unchanged: 'unchanged',
  mixed: 'mixed (some parameters harder, some easier)',
};

/**
 * Therapist console: the adaptive phase's current difficulty (SPEC §8) and the last
 * adjustment with its reason. The current difficulty comes from the state (a tab opened
 * mid-session sees it); the last adjustment from the `difficulty` message, or — for a
 * tab opened after it — the reason the state keeps. Nothing is shown outside adaptive phases.
 */
export function DifficultyPanel({ protocol, last }: { protocol: ProtocolStatus | undefined; last: DifficultyMessage | null }) {
  const current = protocol?.difficulty ?? null;
  if (!current && !last) return null;
  const reason = last?.reason ?? protocol?.difficulty_reason ?? null;
  return (
    <section className="difficulty-panel" aria-labelledby="difficulty-heading" data-testid="difficulty-panel">
      <h3 id="difficulty-heading">Adaptive difficulty</h3>
      <dl className="facts">
        <dt>Current</dt>
        <dd data-testid="difficulty-current">{current ? difficultyText(current) : '—'}</dd>
        {last ? (
          <>
            <dt>Next task</dt>
            <dd data-testid="difficulty-next">
              task {last.task_index + 1}: {DIRECTION_WORDS[last.direction]} — {difficultyText(last.previous)} → {difficultyText(last.difficulty)}
            </dd>
          </>
        ) : null}
        <dt>Reason</dt>
        <dd data-testid="difficulty-reason">{reason ?? 'no adjustment yet'}</dd>
      </dl>
    </section>
  );
}

/**
 * Training view: one calm sentence after a task when the next one changes
 * ("The next task will be a little harder."), only with the score it follows.
 */
export function NextTaskNote({ last, scoreT }: { last: DifficultyMessage | null; scoreT: number | null }) {
  if (!last || scoreT === null || last.t < scoreT) return null;
  return (
    <p className="next-task-note" data-testid="next-task-note" data-direction={last.direction} aria-live="polite">
      {last.patient_message}
    </p>
  );
}
