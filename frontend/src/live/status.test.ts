import { describe, expect, it } from 'vitest';

import { axisToVelocity, keysToVelocity } from './input';
import { activeTerminal, DRIVER_CONFIRM_S, mmss, progressText, protocolLoaded, screenFor, shownDriver, visibleNote, wholeSeconds } from './status';
import { serverMessages } from './generated/fixtures';
import type { StateMessage } from './protocol';

// A rig that is up with nothing running (every field at the gateway's default).
const base: StateMessage = serverMessages.state_idle;
const { reason, code, t, detail } = serverMessages.fault;
const FAULT = { reason, code, t, detail };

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
    expect(progressText({ ...p, step: 'practice', task_index: 0, attempt: 1 })).toBe('Practice run · phase 1 of 2');
    expect(progressText({ ...p, step: 'practice', task_index: 0, attempt: 2 })).toBe('Practice run · phase 1 of 2 · attempt 2');
  });

  it('picks the screen from state (fault first)', () => {
    expect(screenFor(null, true)).toBe('offline');
    expect(screenFor(base, true)).toBe('idle');
    expect(screenFor(withProtocol({ status: 'running', step: 'countdown' }), true)).toBe('countdown');
    expect(screenFor(withProtocol({ status: 'running', step: 'phase_rest' }), true)).toBe('rest');
    expect(screenFor(withProtocol({ status: 'finished', step: 'done' }), true)).toBe('done');
    expect(screenFor(withProtocol({ status: 'running', step: 'task' }, { fault: FAULT }), true)).toBe('fault');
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

describe('the view never contradicts the rig (issue 13)', () => {
  it('shows the gateway driver, not a default, in a newly opened tab', () => {
    // A tab opened after another chose "I'll drive": no click of its own yet.
    expect(shownDriver({ ...base, driver: 'browser' }, null)).toBe('me');
    expect(shownDriver({ ...base, driver: 'virtual' }, null)).toBe('virtual');
  });

  it('shows a click at once, then follows the state', () => {
    const asked = { choice: 'me' as const, t: 10 };
    // The state from before the gateway acted still says virtual: the click shows.
    expect(shownDriver({ ...base, t: 10.02, driver: 'virtual' }, asked)).toBe('me');
    expect(shownDriver({ ...base, t: 10.05, driver: 'browser' }, asked)).toBe('me');
    // Refused or overtaken by another tab: the rig's driver wins once the grace is over.
    expect(shownDriver({ ...base, t: 10 + DRIVER_CONFIRM_S, driver: 'virtual' }, asked)).toBe('virtual');
    // Another tab hands it back later: this tab follows.
    expect(shownDriver({ ...base, t: 30, driver: 'virtual' }, asked)).toBe('virtual');
  });

  it('keeps the page choice for a gateway that does not report the driver', () => {
    expect(shownDriver(base, null)).toBe('virtual');
    expect(shownDriver(base, { choice: 'me', t: 0 })).toBe('me');
    expect(shownDriver(null, { choice: 'me', t: 0 })).toBe('me');
    expect(shownDriver({ ...base, t: 99, driver: null }, { choice: 'me', t: 0 })).toBe('me');
  });

  it('waits for the therapist after a fault reset instead of a frozen step', () => {
    // Reset done, protocol held on the interrupted practice run with 11 s "left".
    const held = withProtocol({ status: 'faulted', step: 'practice', countdown_s: 11.2, task_index: 0, task_count: 2 });
    expect(screenFor(held, true)).toBe('waiting');
    // Still latched: the fault screen, as before.
    expect(screenFor({ ...held, fault: FAULT }, true)).toBe('fault');
    // Resumed: the running step again.
    expect(screenFor(withProtocol({ status: 'running', step: 'practice' }), true)).toBe('practice');
  });

  it('counts a held protocol as loaded, so no demo is offered inside a session', () => {
    for (const status of ['running', 'paused', 'faulted'] as const) {
      expect(protocolLoaded(withProtocol({ status }).protocol)).toBe(true);
    }
    for (const status of ['idle', 'stopped', 'finished'] as const) {
      expect(protocolLoaded(withProtocol({ status }).protocol)).toBe(false);
    }
    expect(protocolLoaded(null)).toBe(false);
  });

  it('drops a transient note once its screen has moved on', () => {
    const note = { text: 'Stop sent to the rig.', screen: 'practice' as const };
    expect(visibleNote(note, 'practice')).toBe('Stop sent to the rig.');
    expect(visibleNote(note, 'fault')).toBeNull();
    expect(visibleNote(note, 'waiting')).toBeNull();
    expect(visibleNote(null, 'idle')).toBeNull();
  });
});
