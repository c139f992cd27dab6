/**
 * Faults are always reported (issue 12 item 11): a fault that arrives while
 * another is latched is shown to the therapist with its technical detail and
 * never replaces the cause; a lost link reads "disconnected"; the person
 * training gets calm plain words, no codes.
 */
import { act, render, screen } from '@testing-library/react';
import { MemoryRouter } from 'react-router';
import { describe, expect, it } from 'vitest';

import { AuthContext } from '../auth';
import { FaultBanner } from '../components/FaultBanner';
import { LiveClient, type SocketLike } from '../live/client';
import { serverMessages } from '../live/generated/fixtures';
import { faultDetailLines, patientFaultText } from '../live/status';
import { TrainingPage } from './TrainingPage';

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
const HELLO = { ...serverMessages.hello, rig: 'serial' };
const WATCHDOG = { reason: 'firmware watchdog', code: 'firmware', t: 1.25, detail: 'status=0x18' };
const COMMS = { reason: 'comms loss: no fresh rig frame', code: 'comms', t: 9.5, detail: '201.30 ms > 200.00 ms' };

function stateMsg(rigState: string, faults: unknown[]) {
  return { ...serverMessages.state_idle, t: 10, rig_state: rigState, fault: faults[0] ?? null, faults };
}

async function connectedClient() {
  const sock = new FakeSocket();
  const client = new LiveClient({ url: async () => 'ws://x', socket: () => sock, reconnect: false });
  client.start();
  await new Promise((r) => setTimeout(r, 0));
  const receive = (m: unknown) => act(() => client.handleText(JSON.stringify(m)));
  receive(HELLO);
  return { client, receive };
}

async function training(role: 'therapist' | 'subject') {
  const { client, receive } = await connectedClient();
  const user = { id: 1, email: 'u@example.org', full_name: null, role };
  const auth = { state: { status: 'signed-in' as const, user }, signedIn: () => {}, signOut: async () => {}, refresh: async () => {} };
  render(
    <AuthContext.Provider value={auth}>
      <MemoryRouter>
        <TrainingPage client={client} />
      </MemoryRouter>
    </AuthContext.Provider>,
  );
  return { client, receive };
}

describe('live client: faults while latched', () => {
  it('adds a fault sent while another is latched and keeps the cause', async () => {
    const { client, receive } = await connectedClient();
    receive({ ...serverMessages.fault, ...WATCHDOG });
    receive({ ...serverMessages.fault, ...COMMS, while_latched: true });
    const snap = client.getSnapshot();
    expect(snap.fault?.code).toBe('firmware');
    expect(snap.faults.map((f) => f.code)).toEqual(['firmware', 'comms']);
    // The state carries the same list; a reset clears it.
    receive(stateMsg('disconnected', [WATCHDOG, COMMS]));
    expect(client.getSnapshot().faults).toHaveLength(2);
    receive({ ...serverMessages.event_task_start, event: 'reset', t: 20, message: 'accepted' });
    expect(client.getSnapshot().fault).toBeNull();
    expect(client.getSnapshot().faults).toEqual([]);
  });
});

describe('fault words', () => {
  it('gives the therapist every fault with its detail, in order', () => {
    expect(faultDetailLines([WATCHDOG, COMMS])).toEqual([
      'firmware watchdog [firmware] (status=0x18) at t = 1.250 s',
      'then: comms loss: no fresh rig frame [comms] (201.30 ms > 200.00 ms) at t = 9.500 s',
    ]);
  });

  it('gives the person training calm words without codes or numbers', () => {
    const lost = patientFaultText(WATCHDOG, 'disconnected');
    expect(lost).toMatch(/lost its connection/);
    expect(patientFaultText(WATCHDOG, 'active')).toMatch(/^The rig stopped to keep you safe\. .*your therapist will restart it\.$/);
    expect(patientFaultText({ ...WATCHDOG, code: 'estop', reason: 'e-stop (ui button)' }, 'active')).toMatch(/Stopped, as asked/);
    expect(patientFaultText(null, 'active')).toBeNull();
    for (const text of [lost, patientFaultText(WATCHDOG, 'active')]) {
      expect(text).not.toMatch(/firmware|watchdog|comms|status|\d/);
    }
  });

  it('lists the later faults under the latched one in the banner', () => {
    render(<FaultBanner fault={WATCHDOG} faults={[WATCHDOG, COMMS]} />);
    expect(screen.getByTestId('fault-banner').dataset.code).toBe('firmware');
    expect(screen.getByTestId('fault-plain').textContent).toMatch(/^The rig stopped to keep the subject safe\. The rig's controller stopped itself\.$/);
    const detail = screen.getByTestId('fault-detail').textContent ?? '';
    for (const part of ['firmware watchdog', 'firmware', 'status=0x18', 't = 1.250 s']) expect(detail).toContain(part);
    expect(screen.getByTestId('fault-later').textContent).toContain('comms loss: no fresh rig frame [comms] (201.30 ms > 200.00 ms)');
  });
});

describe('fault banner: repeats', () => {
  it('folds a run of the same fault into one line with its count and the last numbers', () => {
    const later = [1, 2, 3].map((i) => ({ ...COMMS, t: 9 + i, detail: `20${i}.00 ms > 200.00 ms` }));
    render(<FaultBanner fault={WATCHDOG} faults={[WATCHDOG, ...later, { ...WATCHDOG, t: 20 }]} />);
    const items = Array.from(screen.getByTestId('fault-later').querySelectorAll('li')).map((li) => li.textContent);
    expect(items).toEqual([
      'then: comms loss: no fresh rig frame [comms] × 3, the last (203.00 ms > 200.00 ms) at t = 12.000 s',
      'then: firmware watchdog [firmware] (status=0x18) at t = 20.000 s',
    ]);
  });
});

describe('training view', () => {
  it('tells the subject calmly that the link is lost, without the technical detail', async () => {
    const { receive } = await training('subject');
    receive({ ...serverMessages.fault, ...WATCHDOG });
    receive({ ...serverMessages.fault, ...COMMS, while_latched: true });
    receive(stateMsg('disconnected', [WATCHDOG, COMMS]));
    expect(screen.getByTestId('calm-stop').textContent).toMatch(/lost its connection/);
    expect(screen.queryByTestId('fault-banner')).toBeNull();
    expect(document.body.textContent).not.toMatch(/watchdog|comms loss|status=0x18/);
  });

  it('shows a therapist at the training view the detail as well', async () => {
    const { receive } = await training('therapist');
    receive(stateMsg('disconnected', [WATCHDOG, COMMS]));
    expect(screen.getByTestId('calm-stop').textContent).toMatch(/lost its connection/);
    expect(screen.getByTestId('fault-later').textContent).toContain('comms loss');
  });
});
