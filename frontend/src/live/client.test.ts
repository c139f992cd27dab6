import { describe, expect, it, vi } from 'vitest';

import { LiveClient, type SocketLike } from './client';
import { clientMessages, serverMessages } from './generated/fixtures';

class FakeSocket implements SocketLike {
  readyState = 0;
  sent: string[] = [];
  onopen: ((ev: Event) => void) | null = null;
  onclose: ((ev: CloseEvent) => void) | null = null;
  onerror: ((ev: Event) => void) | null = null;
  onmessage: ((ev: MessageEvent) => void) | null = null;
  closed: number | null = null;
  send(data: string) {
    this.sent.push(data);
  }
  close(code?: number) {
    this.closed = code ?? 1000;
  }
  open() {
    this.readyState = 1;
    this.onopen?.(new Event('open'));
  }
  receive(msg: unknown) {
    this.onmessage?.({ data: JSON.stringify(msg) } as MessageEvent);
  }
}

const HELLO = serverMessages.hello;
const RUNNING = serverMessages.state_running;

function state(extra: Record<string, unknown> = {}, protocol: Record<string, unknown> = {}) {
  return { ...RUNNING, ...extra, protocol: { ...RUNNING.protocol, ...protocol } };
}

function samples(seq: number, t0: number, n = 20) {
  const t = Array.from({ length: n }, (_, i) => t0 + i / 1000);
  const th = t.map(() => 30);
  const nul = t.map(() => null);
  return { ...serverMessages.samples, seq, t, theta_1: th, theta_2: th, theta_ref: nul, theta_upper: nul, theta_lower: nul, omega_1: th, omega_2: th, duty: th };
}

async function connected() {
  const sock = new FakeSocket();
  const client = new LiveClient({ url: async () => 'ws://test/ws', socket: () => sock, reconnect: false });
  client.start();
  await vi.waitFor(() => expect(sock.onmessage).not.toBeNull());
  sock.open();
  sock.receive(HELLO);
  return { client, sock };
}

describe('LiveClient message handling', () => {
  it('opens on hello and fills the ring from samples without notifying React', async () => {
    const { client, sock } = await connected();
    expect(client.getSnapshot().connection).toBe('open');
    const listener = vi.fn();
    client.subscribe(listener);
    sock.receive(samples(1, 1.0));
    sock.receive(samples(2, 1.02));
    expect(client.ring.length).toBe(40);
    expect(client.batches).toBe(2);
    expect(listener).not.toHaveBeenCalled();
    sock.receive(samples(5, 1.04));
    expect(client.seqGaps).toBe(1);
  });

  it('keeps state and the latched fault from state and fault messages', async () => {
    const { client, sock } = await connected();
    sock.receive(state());
    expect(client.getSnapshot().state?.protocol.step).toBe('countdown');
    sock.receive(serverMessages.fault);
    expect(client.getSnapshot().fault?.reason).toBe('e-stop pressed');
    const { reason, code, t, detail } = serverMessages.fault;
    sock.receive(state({ fault: { reason, code, t, detail } }));
    expect(client.getSnapshot().fault?.code).toBe('estop');
    sock.receive(state());
    expect(client.getSnapshot().fault).toBeNull();
  });

  it('shows the score after a task, the retry below 60, and clears it on the next task', async () => {
    const { client, sock } = await connected();
    const events: string[] = [];
    client.onEvent((e) => events.push(e.event));
    sock.receive(serverMessages.event_score);
    expect(client.getSnapshot().score).toMatchObject({ score: 72.5, passed: true, retry: false });
    const score = serverMessages.event_score;
    sock.receive({ ...score, t: 60, task_index: 1, score: 41, passed: false });
    sock.receive({ ...score, event: 'retry', t: 60, task_index: 1, score: 41, passed: null, message: "Let's repeat this one" });
    expect(client.getSnapshot().score).toMatchObject({ score: 41, passed: false, retry: true, taskIndex: 1 });
    sock.receive(serverMessages.event_task_start);
    expect(client.getSnapshot().score).toBeNull();
    expect(events).toEqual(['score', 'score', 'retry', 'task_start']);
  });

  it('marks the score of a practice run as practice', async () => {
    const { client, sock } = await connected();
    sock.receive(state({}, { step: 'practice' }));
    sock.receive({ ...serverMessages.event_score, score: 40, passed: false });
    expect(client.getSnapshot().score?.practice).toBe(true);
    sock.receive(state({}, { step: 'task' }));
    sock.receive({ ...serverMessages.event_score, t: 60, score: 70 });
    expect(client.getSnapshot().score?.practice).toBe(false);
  });

  it('passes beeps to listeners and ignores unknown message types', async () => {
    const { client, sock } = await connected();
    const beeps: (string | null | undefined)[] = [];
    client.onEvent((e) => e.event === 'beep' && beeps.push(e.message));
    sock.receive({ ...serverMessages.event_task_start, event: 'beep', t: 1, message: 'start' });
    sock.receive({ type: 'brand-new-thing', x: 1 });
    sock.onmessage?.({ data: 'not json' } as MessageEvent);
    expect(beeps).toEqual(['start']);
    expect(client.getSnapshot().connection).toBe('open');
  });

  it('refuses a schema version it does not know', async () => {
    const sock = new FakeSocket();
    const client = new LiveClient({ url: async () => 'ws://x', socket: () => sock, reconnect: false });
    client.start();
    await vi.waitFor(() => expect(sock.onmessage).not.toBeNull());
    sock.open();
    sock.receive({ ...HELLO, schema_version: 99 });
    expect(client.getSnapshot().connection).toBe('incompatible');
    expect(sock.closed).toBe(1000);
  });

  it('sends commands as JSON only when open; e-stop carries its source', async () => {
    const { client, sock } = await connected();
    expect(client.send(clientMessages.start_protocol)).toBe(true);
    expect(client.estop('keyboard')).toBe(true);
    expect(sock.sent.map((s) => JSON.parse(s))).toEqual([
      clientMessages.start_protocol,
      { ...clientMessages.estop, source: 'keyboard' },
    ]);
    sock.readyState = 3;
    expect(client.send(clientMessages.pause)).toBe(false);
  });

  it('records rejected commands and a preview reference', async () => {
    const { client, sock } = await connected();
    sock.receive(serverMessages.error);
    expect(client.getSnapshot().error?.command).toBe('limb_input');
    sock.receive(serverMessages.reference);
    expect(client.preview?.length).toBe(2);
    sock.receive({ ...serverMessages.event_task_start, event: 'task_end', t: 20 });
    expect(client.preview).toBeNull();
  });

  it('names the origin the gateway refused (close 4403) and keeps saying so while it retries', async () => {
    vi.useFakeTimers();
    try {
      const socks: FakeSocket[] = [];
      const client = new LiveClient({ url: async () => 'ws://gw:9765/ws?ticket=secret', socket: () => { const s = new FakeSocket(); socks.push(s); return s; } });
      client.start();
      await vi.waitFor(() => expect(socks.length).toBe(1));
      socks[0]?.open();
      socks[0]?.receive({ ...serverMessages.error, message: 'origin http://127.0.0.1:9500 is not allowed', field: 'origin', command: null });
      socks[0]?.onclose?.({ code: 4403, reason: 'origin not allowed: http://127.0.0.1:9500' } as CloseEvent);
      const snap = client.getSnapshot();
      expect(snap.connection).toBe('closed');
      expect(snap.refusedOrigin).toBe('http://127.0.0.1:9500');
      expect(snap.connectionMessage).toContain('http://127.0.0.1:9500');
      expect(snap.error).toBeNull(); // not shown as a rejected command
      expect(snap.gatewayUrl).toBe('ws://gw:9765/ws'); // never the ticket
      await vi.advanceTimersByTimeAsync(600);
      expect(socks.length).toBe(2);
      // The retry does not flash "connecting": the rig is still offline until it opens.
      expect(client.getSnapshot().connection).toBe('closed');
      expect(client.getSnapshot().refusedOrigin).toBe('http://127.0.0.1:9500');
      socks[1]?.open();
      socks[1]?.receive(HELLO);
      expect(client.getSnapshot().connection).toBe('open');
      expect(client.getSnapshot().refusedOrigin).toBeNull();
      client.stop();
    } finally {
      vi.useRealTimers();
    }
  });

  it('reconnects after the socket closes', async () => {
    vi.useFakeTimers();
    try {
      const socks: FakeSocket[] = [];
      const client = new LiveClient({ url: async () => 'ws://x', socket: () => { const s = new FakeSocket(); socks.push(s); return s; } });
      client.start();
      await vi.waitFor(() => expect(socks.length).toBe(1));
      socks[0]?.onclose?.({ code: 1006, reason: '' } as CloseEvent);
      expect(client.getSnapshot().connection).toBe('closed');
      await vi.advanceTimersByTimeAsync(600);
      expect(socks.length).toBe(2);
      client.stop();
    } finally {
      vi.useRealTimers();
    }
  });

  it('renews its ticket halfway through its life, and says so plainly when signed out (4410)', async () => {
    vi.useFakeTimers();
    try {
      const socks: FakeSocket[] = [];
      let n = 0;
      const renew = vi.fn(async () => ({ ticket: `fresh-${++n}`, expiresInS: 60 }));
      const client = new LiveClient({
        url: async () => ({ url: 'ws://gw:9765/ws?ticket=first', expiresInS: 60 }),
        renew,
        socket: () => { const s = new FakeSocket(); socks.push(s); return s; },
      });
      client.start();
      await vi.waitFor(() => expect(socks.length).toBe(1));
      const sock = socks[0] as FakeSocket;
      sock.open();
      sock.receive({ ...HELLO, auth: 'token' });
      await vi.advanceTimersByTimeAsync(29_000);
      expect(renew).not.toHaveBeenCalled();
      await vi.advanceTimersByTimeAsync(1_500);
      expect(sock.sent.map((m) => JSON.parse(m) as unknown)).toEqual([{ ...clientMessages.renew, ticket: 'fresh-1' }]);
      await vi.advanceTimersByTimeAsync(30_000); // and again, before the renewed one lapses
      expect(sock.sent).toHaveLength(2);
      sock.onclose?.({ code: 4410, reason: 'signed out: sign in again' } as CloseEvent);
      expect(client.getSnapshot().connectionMessage).toBe('You were signed out. Sign in again to see the rig.');
      await vi.advanceTimersByTimeAsync(60_000);
      expect(renew).toHaveBeenCalledTimes(2); // nothing renews a closed socket
      client.stop();
    } finally {
      vi.useRealTimers();
    }
  });

  it('does not renew in development (no ticket)', async () => {
    vi.useFakeTimers();
    try {
      const sock = new FakeSocket();
      const renew = vi.fn(async () => ({ ticket: 't', expiresInS: 60 }));
      const client = new LiveClient({ url: async () => 'ws://x', renew, socket: () => sock, reconnect: false });
      client.start();
      await vi.waitFor(() => expect(sock.onmessage).not.toBeNull());
      sock.open();
      sock.receive(HELLO);
      await vi.advanceTimersByTimeAsync(120_000);
      expect(renew).not.toHaveBeenCalled();
      client.stop();
    } finally {
      vi.useRealTimers();
    }
  });
});
