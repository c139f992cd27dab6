import { act, fireEvent, render, screen, waitFor } from '@testing-library/react';
import { MemoryRouter } from 'react-router';
import { afterEach, describe, expect, it, vi } from 'vitest';

import { AuthContext } from '../auth';
import { LiveClient, type SocketLike } from '../live/client';
import { serverMessages } from '../live/generated/fixtures';
import { jsonResponse, stubFetch, type Seen } from '../test/fakeBackend';
import { OTHER_TRAINING_TEXT, TrainingPage } from './TrainingPage';

afterEach(() => {
  vi.unstubAllGlobals();
});

class FakeSocket implements SocketLike {
  readyState = 1;
  sent: unknown[] = [];
  onopen = null;
  onclose = null;
  onerror = null;
  onmessage: ((ev: MessageEvent) => void) | null = null;
  send(data: string) {
    this.sent.push(JSON.parse(data));
  }
  close() {}
}

// Messages start from the fixtures the Python side exports (contracts/examples.py).
const HELLO = serverMessages.hello;

function stateMsg(protocol: Record<string, unknown>, fault: unknown = null) {
  const base = serverMessages.state_running;
  return { ...base, fault, protocol: { ...base.protocol, countdown_s: 2.4, ...protocol } };
}

async function setup(role?: 'admin' | 'therapist' | 'subject', ownSession: string | null = null) {
  // A subject-role user's page asks the backend which session is theirs.
  const seen: Seen[] = stubFetch((req) =>
    req.path === '/api/v1/me/training' ? jsonResponse(200, { subject_code: 'PT-01', session_id: ownSession }) : undefined,
  );
  const sock = new FakeSocket();
  const client = new LiveClient({ url: async () => 'ws://x', socket: () => sock, reconnect: false });
  client.start();
  await new Promise((r) => setTimeout(r, 0));
  const receive = (m: unknown) => act(() => client.handleText(JSON.stringify(m)));
  receive(HELLO);
  const page = (
    <MemoryRouter>
      <TrainingPage client={client} />
    </MemoryRouter>
  );
  if (role === undefined) render(page);
  else {
    const user = { id: 1, email: 'u@example.org', full_name: role === 'subject' ? 'Pat Doe' : null, role, subject: role === 'subject' ? { id: 3, code: 'PT-01' } : null };
    const auth = { state: { status: 'signed-in' as const, user }, signedIn: () => {}, signOut: async () => {}, refresh: async () => {} };
    render(<AuthContext.Provider value={auth}>{page}</AuthContext.Provider>);
  }
  return { client, sock, receive, seen };
}

const recorded = (sessionId: string) => ({ status: 'running', step: 'task', countdown_s: 12, recorded: true, session_id: sessionId });

describe('TrainingPage', () => {
  it('shows the countdown and progress from state', async () => {
    const { receive } = await setup();
    receive(stateMsg({}));
    expect(screen.getByTestId('countdown').textContent).toBe('3');
    expect(screen.getByTestId('progress').textContent).toBe('Task 1 of 2');
  });

  it('stop button and Space / Escape send an e-stop with their source', async () => {
    const { sock } = await setup();
    fireEvent.click(screen.getByTestId('stop-button'));
    fireEvent.keyDown(window, { key: ' ' });
    fireEvent.keyDown(window, { key: 'Escape' });
    expect(sock.sent).toEqual([
      { type: 'estop', source: 'button' },
      { type: 'estop', source: 'keyboard' },
      { type: 'estop', source: 'keyboard' },
    ]);
  });

  it('shows the score, and asks to repeat below 60', async () => {
    const { receive } = await setup();
    receive({ ...serverMessages.event_score, t: 30, task_index: 0, attempt: 1, score: 81.2, passed: true });
    expect(screen.getByTestId('score').textContent).toContain('81');
    expect(screen.getByTestId('score').textContent).toContain('Well done');
    receive({ ...serverMessages.event_score, t: 60, task_index: 1, attempt: 1, score: 42, passed: false });
    receive({ ...serverMessages.event_task_start, event: 'retry', t: 60, task_index: 1, attempt: 1, score: 42 });
    expect(screen.getByTestId('score').textContent).toContain("Let's repeat this one");
    expect(screen.getByTestId('score').dataset.passed).toBe('false');
  });

  it('shows a fault banner with the reason', async () => {
    const { receive } = await setup();
    receive({ ...serverMessages.fault, reason: 'e-stop (ui)', code: 'estop', t: 12 });
    expect(screen.getByTestId('fault-banner').textContent).toContain('e-stop (ui)');
  });

  it('starts the quick demo when idle, and offers the driver toggle on the simulator', async () => {
    const { receive, sock } = await setup();
    receive(stateMsg({ status: 'idle', step: 'idle', task_index: null, task_count: 0, countdown_s: null }));
    fireEvent.click(screen.getByTestId('start-demo'));
    expect(sock.sent).toContainEqual({ type: 'start_protocol', protocol: 'quick-demo' });
    expect(screen.getByTestId('driver-toggle')).toBeTruthy();
  });

  it('tells a subject that the therapist starts, instead of offering a start the gateway refuses', async () => {
    const { receive, sock } = await setup('subject');
    receive(stateMsg({ status: 'idle', step: 'idle', task_index: null, task_count: 0, countdown_s: null }));
    expect(screen.queryByTestId('start-demo')).toBeNull();
    expect(screen.getByTestId('wait-for-therapist').textContent).toContain('therapist');
    fireEvent.click(screen.getByRole('button', { name: /stop/i }));
    expect(sock.sent).toContainEqual({ type: 'estop', source: 'button' });
  });

  it('offers the start to a therapist', async () => {
    const { receive } = await setup('therapist');
    receive(stateMsg({ status: 'idle', step: 'idle', task_index: null, task_count: 0, countdown_s: null }));
    expect(screen.getByTestId('start-demo')).toBeTruthy();
    expect(screen.queryByTestId('wait-for-therapist')).toBeNull();
  });

  it('checks the driver the gateway reports, in a tab that never clicked (issue 13)', async () => {
    const { receive } = await setup();
    receive({ ...stateMsg({ status: 'idle', step: 'idle', task_index: null, task_count: 0, countdown_s: null }), driver: 'browser' });
    expect((screen.getByTestId('drive-me') as HTMLInputElement).checked).toBe(true);
    expect((screen.getByTestId('drive-virtual') as HTMLInputElement).checked).toBe(false);
    // Another tab hands the limb back: this one follows.
    receive({ ...stateMsg({ status: 'idle', step: 'idle', task_index: null, task_count: 0, countdown_s: null }), t: 11, driver: 'virtual' });
    expect((screen.getByTestId('drive-virtual') as HTMLInputElement).checked).toBe(true);
  });

  it('after a fault reset waits for the therapist: no frozen step, no demo button, no old stop note', async () => {
    const { receive } = await setup('therapist');
    receive(stateMsg({ step: 'practice', countdown_s: 11.2 }));
    expect(screen.getByTestId('task-running').textContent).toContain('Practice run');
    fireEvent.click(screen.getByTestId('stop-button'));
    expect(screen.getByText('Stop sent to the rig.')).toBeTruthy();
    const fault = { reason: 'e-stop (button)', code: 'estop', t: 10 };
    receive({ ...serverMessages.fault, ...fault });
    receive(stateMsg({ status: 'faulted', step: 'practice', countdown_s: 11.2 }, fault));
    // The therapist resets the rig; the protocol is held until resumed.
    receive({ ...serverMessages.event_task_start, event: 'reset', t: 12 });
    receive({ ...stateMsg({ status: 'faulted', step: 'practice', countdown_s: 11.2 }), t: 12 });
    expect(screen.getByTestId('waiting-for-therapist').textContent).toContain('Waiting for your therapist to continue.');
    expect(screen.queryByTestId('task-running')).toBeNull();
    expect(screen.queryByText(/11 s left/)).toBeNull();
    expect(screen.queryByTestId('start-demo')).toBeNull();
    expect(screen.queryByText('Stop sent to the rig.')).toBeNull();
  });

  it('hides another person\'s live run from the person training, calmly (issue 13)', async () => {
    const { receive, seen } = await setup('subject', 'mine');
    receive(stateMsg(recorded('someone-else')));
    expect((await screen.findByTestId('other-training')).textContent).toBe(OTHER_TRAINING_TEXT);
    expect(screen.getByTestId('progress').textContent).toBe('Please wait');
    receive({ ...serverMessages.event_score, t: 30, task_index: 0, attempt: 1, score: 81.2, passed: true });
    expect(screen.queryByTestId('score')).toBeNull();
    expect(screen.queryByTestId('task-running')?.closest('[hidden]')).toBeTruthy();
    expect(seen.some((r) => r.path === '/api/v1/me/training')).toBe(true);
    // The stop button stays, whoever's run it is.
    expect(screen.getByTestId('stop-button')).toBeTruthy();
    // Their own session: the run is shown; the other run's score does not come back.
    receive({ ...stateMsg(recorded('mine')), t: 40 });
    await waitFor(() => expect(screen.queryByTestId('other-training')).toBeNull());
    expect(screen.getByTestId('task-running').closest('[hidden]')).toBeNull();
    expect(screen.queryByTestId('score')).toBeNull();
    receive({ ...serverMessages.event_score, t: 60, task_index: 1, attempt: 1, score: 77, passed: true });
    expect(screen.getByTestId('score').textContent).toContain('77');
  });

  it('gives the person training their name, Account and Sign out, and no way into the console', async () => {
    await setup('subject');
    expect(screen.getByTestId('training-me').textContent).toContain('Pat Doe');
    expect(screen.getByTestId('account-link').getAttribute('href')).toBe('/account');
    expect(screen.getByTestId('logout')).toBeTruthy();
    expect(screen.queryByTestId('back-to-console')).toBeNull();
  });

  it('gives staff a way back to the console, and shows them any recorded run', async () => {
    const { receive } = await setup('therapist');
    expect(screen.getByTestId('back-to-console').getAttribute('href')).toBe('/console');
    expect(screen.queryByTestId('training-me')).toBeNull();
    receive(stateMsg(recorded('someone')));
    expect(screen.queryByTestId('other-training')).toBeNull();
  });
});
