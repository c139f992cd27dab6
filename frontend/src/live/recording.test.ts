import { describe, expect, it } from 'vitest';

import { serverMessages } from './generated/fixtures';
import type { ProtocolStatus } from './protocol';
import { recordingText } from './recording';

// A practice run in progress (not recorded), as the gateway reports it.
const running: ProtocolStatus = { ...serverMessages.state_running.protocol, step: 'task', countdown_s: 10 };

describe('recordingText', () => {
  it('calls a run without a subject practice, before Start', () => {
    const r = recordingText(undefined, false, false, undefined, undefined);
    expect(r.recorded).toBe(false);
    expect(r.text).toMatch(/not recorded/);
  });

  it('says a run with a subject is recorded, and where', () => {
    expect(recordingText(undefined, false, false, 'S-100', 'rig-a')).toEqual({
      recorded: true,
      text: 'Recorded as a session for S-100 on rig-a.',
    });
    expect(recordingText(undefined, false, false, 'S-100', undefined).text).toMatch(/this gateway's rig/);
    expect(recordingText(undefined, false, true, undefined, undefined).recorded).toBe(true);
  });

  it("takes the gateway's word during a run", () => {
    expect(recordingText(running, true, false, 'S-100', 'rig-a').recorded).toBe(false);
    const recorded = recordingText({ ...running, recorded: true, session_id: '7b888bc6-aaaa' }, true, false, undefined, undefined);
    expect(recorded).toEqual({ recorded: true, text: 'Recording session 7b888bc6: every task is kept.' });
    // A stale state (gateway gone) is not a run in progress: back to what the form says.
    expect(recordingText(running, false, false, 'S-100', 'rig-a').recorded).toBe(true);
  });
});
