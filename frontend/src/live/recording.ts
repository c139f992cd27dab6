import type { ProtocolStatus } from './protocol';

/**
 * What the console says about recording, before Start and during the run
 * (issue 12): a run with a subject is always recorded as a session; without
 * one it is a practice run of which nothing is kept. During a run the
 * gateway's own word (`state.protocol.recorded`) wins.
 */
export function recordingText(
  p: ProtocolStatus | undefined,
  running: boolean,
  scheduled: boolean,
  subjectCode: string | undefined,
  rigName: string | undefined,
): { recorded: boolean; text: string } {
  if (running && p) {
    return p.recorded
      ? { recorded: true, text: `Recording session ${p.session_id?.slice(0, 8) ?? ''}: every task is kept.` }
      : { recorded: false, text: 'Practice run: not recorded. Nothing from this run is kept.' };
  }
  if (scheduled) return { recorded: true, text: 'Recorded: runs the scheduled session.' };
  if (subjectCode) {
    const where = rigName ? ` on ${rigName}` : " on this gateway's rig";
    return { recorded: true, text: `Recorded as a session for ${subjectCode}${where}.` };
  }
  return { recorded: false, text: 'Practice run: not recorded. Choose a subject to record a session.' };
}
