import { act, render, screen } from '@testing-library/react';
import { MemoryRouter } from 'react-router';
import { afterEach, describe, expect, it, vi } from 'vitest';

import { LiveClient, type SocketLike } from '../live/client';
import { serverMessages } from '../live/generated/fixtures';
import { stubFetch } from '../test/fakeBackend';
import { TrainingPage } from '../pages/TrainingPage';
import { DifficultyPanel, NextTaskNote, difficultyText } from './DifficultyPanel';

afterEach(() => {
  vi.unstubAllGlobals();
});

// Messages start from the fixtures the Python side exports (contracts/examples.py).
const harder = serverMessages.difficulty_harder;
const easier = serverMessages.difficulty_easier;
const adaptiveState = serverMessages.state_adaptive;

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

async function liveClient() {
  const client = new LiveClient({ url: async () => 'ws://x', socket: () => new FakeSocket(), reconnect: false });
  client.start();
  await new Promise((r) => setTimeout(r, 0));
  const receive = (m: unknown) => act(() => client.handleText(JSON.stringify(m)));
  receive(serverMessages.hello);
  return { client, receive };
}

describe('DifficultyPanel (therapist console)', () => {
  it('shows nothing outside adaptive phases', () => {
    const { container } = render(<DifficultyPanel protocol={serverMessages.state_running.protocol} last={null} />);
    expect(container.textContent).toBe('');
  });

  it('a tab opened mid-session shows the current difficulty and the last reason from the state', () => {
    render(<DifficultyPanel protocol={adaptiveState.protocol} last={null} />);
    expect(screen.getByTestId('difficulty-current').textContent).toBe('band 3.6°, speed 8.9°/s, peaks ×1.11');
    expect(screen.getByTestId('difficulty-reason').textContent).toBe(adaptiveState.protocol.difficulty_reason);
    expect(screen.queryByTestId('difficulty-next')).toBeNull();
  });

  it('the last adjustment names the next task, its direction, before → after and the reason', () => {
    render(<DifficultyPanel protocol={adaptiveState.protocol} last={easier} />);
    expect(screen.getByTestId('difficulty-next').textContent).toBe(
      'task 3: easier — band 3.6°, speed 8.9°/s, peaks ×1.11 → band 4.0°, speed 8.0°/s, peaks ×1.00',
    );
    expect(screen.getByTestId('difficulty-reason').textContent).toContain('because score was below target');
  });

  it('formats d, v and s in degrees, degrees per second and a factor', () => {
    expect(difficultyText(harder.difficulty)).toBe('band 3.6°, speed 8.9°/s, peaks ×1.11');
  });
});

describe('LiveClient and the difficulty message', () => {
  it('keeps the last change until the next protocol starts', async () => {
    const { client, receive } = await liveClient();
    expect(client.getSnapshot().difficulty).toBeNull();
    receive(harder);
    expect(client.getSnapshot().difficulty).toEqual(harder);
    receive(easier);
    expect(client.getSnapshot().difficulty?.direction).toBe('easier');
    receive({ ...serverMessages.event_task_start, event: 'protocol_start' });
    expect(client.getSnapshot().difficulty).toBeNull();
  });
});

describe('NextTaskNote (patient view)', () => {
  it('says the calm sentence only with the score it follows', () => {
    const { rerender } = render(<NextTaskNote last={harder} scoreT={30.0} />);
    expect(screen.getByTestId('next-task-note').textContent).toBe('The next task will be a little harder.');
    // A change from before this score belongs to an earlier task: not repeated.
    rerender(<NextTaskNote last={harder} scoreT={40.0} />);
    expect(screen.queryByTestId('next-task-note')).toBeNull();
    rerender(<NextTaskNote last={null} scoreT={30.0} />);
    expect(screen.queryByTestId('next-task-note')).toBeNull();
  });

  it('the training page shows it under the score, with no numbers', async () => {
    stubFetch(() => undefined);
    const { client, receive } = await liveClient();
    render(
      <MemoryRouter>
        <TrainingPage client={client} />
      </MemoryRouter>,
    );
    receive({ ...adaptiveState, protocol: { ...adaptiveState.protocol, step: 'rest', countdown_s: 4 } });
    receive(serverMessages.event_score);
    expect(screen.queryByTestId('next-task-note')).toBeNull();
    receive(harder);
    const note = screen.getByTestId('next-task-note');
    expect(note.textContent).toBe('The next task will be a little harder.');
    expect(note.textContent).not.toMatch(/\d/);
    // The next task starts: the score and the note go.
    receive(serverMessages.event_task_start);
    expect(screen.queryByTestId('next-task-note')).toBeNull();
  });
});
