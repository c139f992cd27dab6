import { describe, expect, it } from 'vitest';

import { axisToVelocity, keysToVelocity } from './input';
import { activeTerminal, mmss, progressText, screenFor, wholeSeconds } from './status';
import type { StateMessage } from './protocol';

const base: StateMessage = {
  type: 'state',
  t: 1,
  rig_state: 'active',
  fault: null,
  master: null,
  mode: null,
  direction: null,
  pattern: null,
  protocol: {
    status: 'idle',
    protocol: null,
    phase_index: null,
    phase_count: 0,
    task_index: null,
    task_count: 0,
    attempt: 0,
    step: 'idle',
    countdown_s: null,
    last_score: null,
  },
  outbox: { count: 0, oldest_age_s: null },
  loop: { ticks: 0, overruns: 0, lateness_p99_ms: null, comms: { frames: 0, crc_errors: 0, framing_errors: 0, oversize: 0, unknown_type: 0, seq_gaps: 0, frames_lost: 0, stale: 0 } },
};

function withProtocol(p: Partial<StateMessage['protocol']>, extra: Partial<StateMessage> = {}): StateMessage {
  return { ...base, ...extra, protocol: { ...base.protocol, ...p } };
}

describe('status words', () => {
  it('names the active limb from the direction', () => {
    expect(activeTerminal('left-to-right')).toBe(1);
    expect(activeTerminal('right-to-left')).toBe(2);
    expect(activeTerminal(null)).toBe(1);
  });

  it('shows task k of n, phase and attempt', () => {
    expect(progressText(base.protocol)).toBeNull();
    const p = withProtocol({ status: 'running', task_index: 1, task_count: 7, phase_index: 0, phase_count: 2, attempt: 2 }).protocol;
    expect(progressText(p)).toBe('Task 2 of 7 · phase 1 of 2 · attempt 2');
  });

  it('picks the screen from state (fault first)', () => {
    expect(screenFor(null, true)).toBe('offline');
    expect(screenFor(base, true)).toBe('idle');
    expect(screenFor(withProtocol({ status: 'running', step: 'countdown' }), true)).toBe('countdown');
    expect(screenFor(withProtocol({ status: 'running', step: 'phase_rest' }), true)).toBe('rest');
    expect(screenFor(withProtocol({ status: 'finished', step: 'done' }), true)).toBe('done');
    expect(screenFor(withProtocol({ status: 'running', step: 'task' }, { fault: { reason: 'x', code: 'estop', t: 1 } }), true)).toBe('fault');
  });

  it('formats countdowns', () => {
    expect(wholeSeconds(2.01)).toBe(3);
    expect(wholeSeconds(3)).toBe(3);
    expect(wholeSeconds(-1)).toBe(0);
    expect(mmss(75.2)).toBe('1:16');
    expect(mmss(4)).toBe('4 s');
  });
});

describe('input mapping', () => {
  it('maps keys and sticks to velocity with a dead zone', () => {
    expect(keysToVelocity(true, false, 20)).toBe(20);
    expect(keysToVelocity(true, true, 20)).toBe(0);
    expect(keysToVelocity(false, true, 20)).toBe(-20);
    expect(axisToVelocity(0.1, 30)).toBe(0);
    expect(axisToVelocity(-1, 30)).toBe(30);
    expect(axisToVelocity(1, 30)).toBe(-30);
  });
});
