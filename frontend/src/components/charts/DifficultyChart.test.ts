import { describe, expect, it } from 'vitest';

import type { DifficultyHistory, TaskDifficulty } from '../../api/generated/types.gen';
import { phaseNames, sessionSeries, taskSeries } from './DifficultyChart';

function task(session: number, index: number, d: number, v: number, s: number, score: number | null, phase = 'demo'): TaskDifficulty {
  return {
    session_id: `s${session}`,
    session_number: session,
    task_id: `t${session}-${index}`,
    phase_index: 0,
    phase_name: phase,
    task_index: index,
    attempt: 1,
    kind: 'task',
    started_at: '2026-06-01T09:00:00Z',
    score,
    difficulty: { band_width_deg: d, speed_dps: v, peak_scale: s },
    delta_k: -0.01,
    direction: 'harder',
    after: null,
    clipped_at: {},
  };
}

const HISTORY: DifficultyHistory = {
  subject_id: 1,
  reset_at: null,
  next_start: { demo: { band_width_deg: 3.5, speed_dps: 9, peak_scale: 1.1 } },
  tasks: [task(1, 0, 4, 8, 1, 70), task(1, 1, 3.8, 8.4, 1.05, null), task(2, 0, 3.6, 8.8, 1.1, 90), task(2, 0, 6, 6, 0.8, 50, 'warm-up')],
  sessions: [
    {
      session_id: 's1',
      session_number: 1,
      session_date: '2026-06-01T09:00:00Z',
      status: 'completed',
      phase_name: 'demo',
      tasks: 2,
      mean_score: 70,
      start: { band_width_deg: 4, speed_dps: 8, peak_scale: 1 },
      reached: { band_width_deg: 3.6, speed_dps: 8.8, peak_scale: 1.1 },
      delta_k_sum: -0.02,
      direction: 'harder',
    },
    {
      session_id: 's2',
      session_number: 2,
      session_date: '2026-06-02T09:00:00Z',
      status: 'completed',
      phase_name: 'demo',
      tasks: 1,
      mean_score: null,
      start: { band_width_deg: 3.6, speed_dps: 8.8, peak_scale: 1.1 },
      reached: { band_width_deg: 3.5, speed_dps: 9, peak_scale: 1.2 },
      delta_k_sum: -0.01,
      direction: 'harder',
    },
  ],
};

describe('difficulty chart data', () => {
  it('puts each adaptive task of one phase in order, labelled by session and task, scale in percent', () => {
    const s = taskSeries(HISTORY, 'demo');
    expect(s.x).toEqual([1, 2, 3]);
    expect(s.labels).toEqual(['S1·1', 'S1·2', 'S2·1']);
    expect(s.bandDeg).toEqual([4, 3.8, 3.6]);
    expect(s.speedDps).toEqual([8, 8.4, 8.8]);
    expect(s.scalePct.map((p) => Math.round((p ?? NaN) * 1e9) / 1e9)).toEqual([100, 105, 110]);
    // A task that could not be scored is a gap, not a zero.
    expect(s.score).toEqual([70, null, 90]);
  });

  it('gives one point per session at the difficulty it reached, beside its mean score', () => {
    const s = sessionSeries(HISTORY, 'demo');
    expect(s.x).toEqual([1, 2]);
    expect(s.labels).toEqual(['Session 1', 'Session 2']);
    expect(s.bandDeg).toEqual([3.6, 3.5]);
    expect(s.scalePct[1]).toBeCloseTo(120);
    expect(s.score).toEqual([70, null]);
  });

  it('lists the adaptive phases once, in the order they first ran', () => {
    expect(phaseNames(HISTORY)).toEqual(['demo', 'warm-up']);
    expect(taskSeries(HISTORY, 'warm-up').bandDeg).toEqual([6]);
  });
});
