import type { ScoreInfo } from '../live/client';

export const PASS_SCORE = 60;

/** The score of the task just finished, against the pass line at 60. */
export function ScoreCard({ score }: { score: ScoreInfo }) {
  const value = Math.round(score.score);
  const passed = score.passed && !score.retry;
  const tone = score.practice || passed ? 'score-card--pass' : 'score-card--retry';
  return (
    <section
      className={`score-card ${tone}`}
      data-testid="score"
      data-score={score.score.toFixed(1)}
      data-passed={String(passed)}
      data-retry={String(score.retry)}
      data-practice={String(score.practice)}
      data-task-index={score.taskIndex ?? ''}
      data-attempt={score.attempt ?? ''}
      aria-live="polite"
    >
      <p className="score-card__label">{score.practice ? 'Practice run — your score' : 'Your score'}</p>
      <p className="score-card__value">{value}</p>
      <div className="score-meter" aria-hidden="true">
        <div className="score-meter__fill" style={{ width: `${Math.max(0, Math.min(100, score.score))}%` }} />
        <div className="score-meter__pass" style={{ left: `${PASS_SCORE}%` }}>
          <span>{PASS_SCORE}</span>
        </div>
      </div>
      <p className="score-card__message">
        {score.practice ? (
          <>
            <span aria-hidden="true">✓ </span>Practice done — the scored tasks come next.
          </>
        ) : passed ? (
          <>
            <span aria-hidden="true">✓ </span>Well done — that one counts.
          </>
        ) : score.retry ? (
          <>
            <span aria-hidden="true">↻ </span>Let&apos;s repeat this one.
          </>
        ) : (
          <>
            <span aria-hidden="true">→ </span>Below the pass line — on to the next one.
          </>
        )}
      </p>
      <p className="score-card__hint">Pass line: {PASS_SCORE}</p>
    </section>
  );
}
