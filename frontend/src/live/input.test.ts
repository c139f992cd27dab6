import { afterEach, beforeEach, describe, expect, it, vi } from 'vitest';

import type { LiveClient } from './client';
import { InputDriver } from './input';
import { clientMessages } from './generated/fixtures';
import type { ClientCommand } from './protocol';

function fakeClient() {
  const sent: ClientCommand[] = [];
  const client = { send: (c: ClientCommand) => (sent.push(c), true) } as unknown as LiveClient;
  return { client, sent };
}

describe('InputDriver', () => {
  beforeEach(() => vi.useFakeTimers());
  afterEach(() => vi.useRealTimers());

  it('sends velocity at 50 Hz while a key is held, then one zero', () => {
    const { client, sent } = fakeClient();
    const el = document.createElement('div');
    const drv = new InputDriver(client, el, { yToDegrees: () => 0, currentAngle: () => 10 });
    drv.setEnabled(true);
    vi.advanceTimersByTime(100);
    expect(sent).toEqual([]); // nothing active: silence
    window.dispatchEvent(new KeyboardEvent('keydown', { key: 'ArrowUp' }));
    vi.advanceTimersByTime(200);
    expect(sent.length).toBe(10);
    expect(sent[0]).toEqual({ ...clientMessages.limb_input, velocity_dps: 20 });
    window.dispatchEvent(new KeyboardEvent('keyup', { key: 'ArrowUp' }));
    vi.advanceTimersByTime(200);
    expect(sent.length).toBe(11);
    expect(sent[10]).toEqual({ ...clientMessages.limb_input, velocity_dps: 0 });
    drv.dispose();
  });

  it('maps a drag to position_deg and stops listening when disabled', () => {
    const { client, sent } = fakeClient();
    const el = document.createElement('div');
    const drv = new InputDriver(client, el, { yToDegrees: (y) => 100 - y, currentAngle: () => 0 });
    drv.setEnabled(true);
    el.dispatchEvent(new PointerEvent('pointerdown', { clientY: 60, pointerId: 1 }));
    drv.tick();
    el.dispatchEvent(new PointerEvent('pointermove', { clientY: 30, pointerId: 1 }));
    drv.tick();
    expect(sent).toEqual([
      { ...clientMessages.limb_input_position, position_deg: 40 },
      { ...clientMessages.limb_input_position, position_deg: 70 },
    ]);
    drv.setEnabled(false);
    expect(sent.at(-1)).toEqual({ ...clientMessages.limb_input, velocity_dps: 0 });
    const n = sent.length;
    window.dispatchEvent(new KeyboardEvent('keydown', { key: 'ArrowDown' }));
    vi.advanceTimersByTime(200);
    expect(sent.length).toBe(n);
  });
});
