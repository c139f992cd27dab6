/**
 * The console (issue 13): the subject preselected from `?subject=`, links to the
 * subject page and the session report, the loop counters behind a collapsed
 * "Rig health", the fault's technical detail for the therapist, and the focus
 * kept on a control when the pressed button disables itself.
 */
import { act, fireEvent, render, screen, waitFor } from '@testing-library/react';
import { MemoryRouter, Route, Routes, useLocation } from 'react-router';
import { afterEach, beforeEach, describe, expect, it, vi } from 'vitest';

import { LiveClient, type SocketLike } from '../live/client';
import { serverMessages } from '../live/generated/fixtures';
import { ConsolePage } from './ConsolePage';

class FakeSocket implements SocketLike {
  readyState = 1;
  sent: Array<Record<string, unknown>> = [];
  onopen = null;
  onclose = null;
  onerror = null;
  onmessage: ((ev: MessageEvent) => void) | null = null;
  send(data: string) {
    this.sent.push(JSON.parse(data) as Record<string, unknown>);
  }
  close() {}
}

// Messages start from the fixtures the Python side exports (contracts/examples.py).
const HELLO = serverMessages.hello;
const COMMS = { reason: 'comms loss: no fresh rig frame', code: 'comms', t: 9.5, detail: '201.30 ms > 200.00 ms' };

function subject(id: number, code: string) {
  return {
    id, code, year_of_birth: null, sex: null, height_cm: null, weight_kg: null, dominant_hand: null, impaired_side: null,
    diagnosis: null, group_label: null, notes: null, rom_left_min_deg: 0, rom_left_max_deg: 90, rom_right_min_deg: 0,
    rom_right_max_deg: 80, created_at: '2026-01-01T00:00:00Z', updated_at: '2026-01-01T00:00:00Z', archived_at: null,
  };
}

function stateMsg(status: string, extra: Record<string, unknown> = {}) {
  const base = serverMessages.state_idle;
  return {
    ...base,
    t: 10,
    protocol: {
      ...serverMessages.state_running.protocol,
      status, task_count: 3, step: 'task', countdown_s: null, recorded: true,
      session_id: 'abcdef12-0000-0000-0000-000000000000',
    },
    loop: { ...base.loop, ticks: 1234, overruns: 3, lateness_p99_ms: 0.42 },
    ...extra,
  };
}

function json(body: unknown, status = 200): Response {
  return new Response(JSON.stringify(body), { status, headers: { 'Content-Type': 'application/json' } });
}

let fetchMock: ReturnType<typeof vi.fn>;
beforeEach(() => {
  fetchMock = vi.fn(async (request: Request) => {
    const path = new URL(request.url).pathname;
    if (path === '/api/v1/subjects') return json({ items: [subject(3, 'S-003'), subject(7, 'S-007')], total: 2, page: 1, page_size: 100 });
    if (path === '/api/v1/subjects/42') return json(subject(42, 'S-042'));
    if (/^\/api\/v1\/subjects\/\d+\/sessions$/.test(path)) return json([]);
    if (path === '/api/v1/rigs') return json([]);
    return json({ error: { status: 404, code: 'not_found', message: 'Not found', fields: {} } }, 404);
  });
  vi.stubGlobal('fetch', fetchMock);
});
afterEach(() => vi.unstubAllGlobals());

function Where() {
  const location = useLocation();
  return <output data-testid="where">{location.pathname + location.search}</output>;
}

async function renderConsole(entry = '/console') {
  const sock = new FakeSocket();
  const client = new LiveClient({ url: async () => 'ws://x', socket: () => sock, reconnect: false });
  client.start();
  await new Promise((r) => setTimeout(r, 0));
  const receive = (m: unknown) => act(() => client.handleText(JSON.stringify(m)));
  receive(HELLO);
  render(
    <MemoryRouter initialEntries={[entry]}>
      <Routes>
        <Route path="/console" element={<><ConsolePage client={client} /><Where /></>} />
        <Route path="*" element={<Where />} />
      </Routes>
    </MemoryRouter>,
  );
  return { client, sock, receive };
}

describe('ConsolePage', () => {
  it('preselects the subject named in ?subject= and links to its page', async () => {
    await renderConsole('/console?subject=7');
    const select = screen.getByTestId('console-subject') as HTMLSelectElement;
    await waitFor(() => expect(select.value).toBe('7'));
    expect(select.selectedOptions[0]?.textContent).toBe('S-007');
    const link = await screen.findByTestId('console-subject-link');
    expect(link.getAttribute('href')).toBe('/subjects/7');
    expect(screen.getByTestId('console-recording').dataset.recorded).toBe('true');
    // Choosing another subject keeps the address in step.
    fireEvent.change(select, { target: { value: '3' } });
    expect(screen.getByTestId('where').textContent).toBe('/console?subject=3');
    expect(screen.getByTestId('console-subject-link').getAttribute('href')).toBe('/subjects/3');
  });

  it('fetches a preselected subject that is not on the first page', async () => {
    await renderConsole('/console?subject=42');
    await waitFor(() => expect((screen.getByTestId('console-subject') as HTMLSelectElement).value).toBe('42'));
    expect(screen.getByTestId('console-subject-link').textContent).toContain('S-042');
  });

  it('without a subject it is a demo and there is no subject link', async () => {
    await renderConsole('/console');
    await waitFor(() => expect(fetchMock).toHaveBeenCalled());
    expect((screen.getByTestId('console-subject') as HTMLSelectElement).value).toBe('');
    expect(screen.queryByTestId('console-subject-link')).toBeNull();
  });

  it('links to the report of the running recorded session', async () => {
    const { receive } = await renderConsole('/console?subject=7');
    receive(stateMsg('running'));
    const link = screen.getByTestId('console-report-link');
    expect(link.getAttribute('href')).toBe('/sessions/abcdef12-0000-0000-0000-000000000000/report');
    receive(stateMsg('finished'));
    expect(screen.getByTestId('console-report-link').textContent).toMatch(/last session/);
  });

  it('keeps the loop counters behind a collapsed "Rig health" detail', async () => {
    const { receive } = await renderConsole();
    receive(stateMsg('idle'));
    const health = screen.getByTestId('rig-health') as HTMLDetailsElement;
    expect(health.tagName).toBe('DETAILS');
    expect(health.open).toBe(false);
    expect(health.querySelector('summary')?.textContent).toBe('Rig health');
    expect(health.contains(screen.getByTestId('rig-loop'))).toBe(true);
    expect(health.contains(screen.getByTestId('rig-comms'))).toBe(true);
    expect(screen.getByTestId('rig-loop').textContent).toContain('3 overruns');
    // The counter's name is the glossary's, explained on focus.
    expect(health.querySelector('[data-term=overruns]')).not.toBeNull();
    // Nothing about overruns outside the detail.
    const outside = document.querySelector('.console')!.cloneNode(true) as HTMLElement;
    outside.querySelector('[data-testid=rig-health]')?.remove();
    expect(outside.textContent).not.toMatch(/overrun|lateness|CRC/i);
  });

  it('shows the therapist the fault in plain words first, then reason, code and numbers', async () => {
    const { receive } = await renderConsole();
    receive({ ...serverMessages.fault, ...COMMS });
    const banner = screen.getByTestId('fault-banner');
    expect(screen.getByTestId('fault-plain').textContent).toBe('The rig stopped to keep the subject safe. The rig lost contact with this computer.');
    const detail = screen.getByTestId('fault-detail').textContent ?? '';
    expect(detail).toContain('comms loss: no fresh rig frame');
    expect(detail).toContain('comms');
    expect(detail).toContain('201.30 ms > 200.00 ms');
    expect(detail).toContain('t = 9.500 s');
    expect(banner.dataset.code).toBe('comms');
    expect(screen.getByTestId('rig-fault').textContent).toContain('201.30 ms > 200.00 ms');
    expect((screen.getByTestId('console-reset') as HTMLButtonElement).disabled).toBe(false);
    // A reset is offered right by the cause, behind the same confirm step.
    fireEvent.click(screen.getByTestId('fault-reset'));
    expect(screen.getByTestId('reset-dialog')).toBeTruthy();
    expect(document.activeElement).toBe(screen.getByTestId('dialog-cancel'));
  });

  it('puts the e-stop first among the page controls and sends it', async () => {
    const { sock } = await renderConsole();
    const controls = Array.from(document.querySelectorAll<HTMLElement>('.console button, .console select, .console a, .console summary'));
    expect(controls[0]?.dataset.testid).toBe('console-estop');
    fireEvent.click(screen.getByTestId('console-estop'));
    expect(sock.sent.some((m) => m.type === 'estop')).toBe(true);
  });

  it('moves the focus on when the pressed button disables itself', async () => {
    const { receive } = await renderConsole();
    receive(stateMsg('running'));
    const pause = screen.getByTestId('console-pause') as HTMLButtonElement;
    pause.focus();
    expect(document.activeElement).toBe(pause);
    fireEvent.click(pause);
    receive(stateMsg('paused'));
    expect(pause.disabled).toBe(true);
    expect(document.activeElement).toBe(screen.getByTestId('console-resume'));
    fireEvent.click(screen.getByTestId('console-resume'));
    receive(stateMsg('running'));
    expect(document.activeElement).toBe(screen.getByTestId('console-pause'));
  });
});
