/**
 * The console's range-of-motion check (issue 16 item 1): the commands it sends, the
 * live extremes it shows, the assessment it saves and the confirm step before the
 * range becomes the subject's.
 */
import { act, fireEvent, render, screen, waitFor } from '@testing-library/react';
import { afterEach, beforeEach, describe, expect, it, vi } from 'vitest';

import type { Subject } from '../api/client';
import { LiveClient, type SocketLike } from '../live/client';
import { serverMessages } from '../live/generated/fixtures';
import { useLiveSnapshot } from '../live/useLive';
import { RomCheckPanel } from './RomCheckPanel';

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

const SUBJECT = { id: 5, code: 'S-005' } as Subject;

function json(body: unknown, status = 200): Response {
  return new Response(JSON.stringify(body), { status, headers: { 'Content-Type': 'application/json' } });
}

let requests: Array<{ method: string; path: string; search: string; body: unknown }>;
beforeEach(() => {
  requests = [];
  vi.stubGlobal(
    'fetch',
    vi.fn(async (request: Request) => {
      const url = new URL(request.url);
      const text = await request.text();
      requests.push({ method: request.method, path: url.pathname, search: url.search, body: text ? JSON.parse(text) : null });
      if (url.pathname === '/api/v1/subjects/5/assessments') return json({ id: 31 }, 201);
      if (url.pathname === '/api/v1/subjects/5') return json({ id: 5, code: 'S-005' });
      return json({ error: { status: 404, code: 'not_found', message: 'Not found', fields: {} } }, 404);
    }),
  );
});
afterEach(() => vi.unstubAllGlobals());

function Harness({ client, subject }: { client: LiveClient; subject?: Subject }) {
  const snap = useLiveSnapshot(client);
  return <RomCheckPanel client={client} snap={snap} subject={subject} protocolRunning={false} />;
}

async function setup(subject: Subject | null = SUBJECT) {
  const sock = new FakeSocket();
  const client = new LiveClient({ url: async () => 'ws://x', socket: () => sock, reconnect: false });
  client.start();
  await new Promise((r) => setTimeout(r, 0));
  const receive = (m: unknown) => act(() => client.handleText(JSON.stringify(m)));
  receive(serverMessages.hello);
  render(<Harness client={client} subject={subject ?? undefined} />);
  return { sock, receive };
}

describe('RomCheckPanel', () => {
  it('starts a check of the chosen handle and method, shows its extremes and captures', async () => {
    const { sock, receive } = await setup();
    fireEvent.change(screen.getByTestId('rom-side'), { target: { value: 'right' } });
    fireEvent.change(screen.getByTestId('rom-method'), { target: { value: 'active' } });
    fireEvent.click(screen.getByTestId('rom-start'));
    expect(sock.sent.at(-1)).toEqual({ type: 'rom_check_start', side: 'right', method: 'active' });
    receive({ ...serverMessages.rom_check, side: 'right', method: 'active' });
    expect(screen.getByTestId('rom-min').textContent).toBe('-2.0°');
    expect(screen.getByTestId('rom-max').textContent).toBe('95.0°');
    expect((screen.getByTestId('rom-start') as HTMLButtonElement).disabled).toBe(true);
    fireEvent.click(screen.getByTestId('rom-capture'));
    expect(sock.sent.at(-1)).toEqual({ type: 'rom_check_capture' });
    // A refused capture names the field; the check's end clears it.
    receive({ type: 'error', message: 'the handle moved through 2.0°, less than the 5°', field: 'range_deg', command: 'rom_check_capture' });
    expect(screen.getByTestId('rom-error').textContent).toContain('range_deg');
    receive({ ...serverMessages.rom_check_captured, side: 'right', method: 'active' });
    expect(screen.queryByTestId('rom-error')).toBeNull();
    expect(screen.getByTestId('rom-result').textContent).toContain('-2.0° to 110.0°');
  });

  it('saves the capture as an assessment, then applies it only after the confirm step', async () => {
    const { receive } = await setup();
    receive({ ...serverMessages.rom_check_captured, side: 'right', method: 'active', min_deg: 4.04, max_deg: 97.96 });
    expect((screen.getByTestId('rom-apply') as HTMLButtonElement).disabled).toBe(true); // save first
    fireEvent.click(screen.getByTestId('rom-save'));
    expect(screen.getByTestId('rom-save-error').textContent).toContain('Assessor');
    expect(requests).toHaveLength(0);
    fireEvent.change(screen.getByTestId('rom-assessor'), { target: { value: 'PT Lee' } });
    fireEvent.click(screen.getByTestId('rom-save'));
    await screen.findByTestId('rom-saved');
    const saved = requests[0]!;
    expect(saved.method).toBe('POST');
    expect(saved.search).toBe(''); // not applied with it
    expect(saved.body).toMatchObject({ assessor: 'PT Lee', rom_method: 'active', rom_right_min_deg: 4, rom_right_max_deg: 98 });
    expect(saved.body).not.toHaveProperty('rom_left_min_deg');
    // Cancelling the confirm sends nothing.
    fireEvent.click(screen.getByTestId('rom-apply'));
    fireEvent.click(screen.getByTestId('dialog-cancel'));
    expect(requests).toHaveLength(1);
    fireEvent.click(screen.getByTestId('rom-apply'));
    fireEvent.click(screen.getByTestId('rom-apply-confirm'));
    await waitFor(() => expect(screen.getByTestId('rom-saved').textContent).toContain('Applied'));
    const applied = requests[1]!;
    expect(applied.method).toBe('PATCH');
    expect(applied.path).toBe('/api/v1/subjects/5');
    expect(applied.body).toEqual({ rom_right_min_deg: 4, rom_right_max_deg: 98 });
  });

  it('says plainly that a fault stopped the check and offers nothing to save', async () => {
    const { receive } = await setup();
    receive(serverMessages.rom_check_faulted);
    expect(screen.getByTestId('rom-faulted').textContent).toContain('position fault');
    expect(screen.queryByTestId('rom-result')).toBeNull();
  });

  it('asks for a subject before saving', async () => {
    const { receive } = await setup(null);
    receive(serverMessages.rom_check_captured);
    expect(screen.getByTestId('rom-no-subject')).toBeTruthy();
    expect(screen.queryByTestId('rom-save')).toBeNull();
  });
});
