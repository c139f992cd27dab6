import { render, screen, within } from '@testing-library/react';
import { MemoryRouter, Route, Routes } from 'react-router';
import { describe, expect, it, vi } from 'vitest';

import type { SessionReport, TaskOut } from '../api/client';
import { SessionReportPage } from './SessionReportPage';
import { PrintTrajectory, niceStep, timelineSentences } from './SessionReportPage.parts';

const T0 = Date.parse('2026-06-01T09:00:00Z');
const iso = (s: number) => new Date(T0 + s * 1000).toISOString();

function task(over: Partial<TaskOut> & { id: string }): TaskOut {
  return {
    session_id: 'sess-1',
    phase_index: 0,
    task_index: 0,
    attempt: 1,
    kind: 'task',
    status: 'completed',
    fault_reason: null,
    mode: 'active-assisted',
    direction: 'left-to-right',
    pattern: 'bimanual',
    measured_side: 2,
    parameters: {},
    started_at: iso(0),
    duration_s: 20,
    sample_count: 20000,
    passed: true,
    metrics: { score: 80, theta_bar_deg: 0.2, theta_sd_deg: 0.4, omega_sd_dps: 1, rom_deg: 30, travel_deg: 60, efficiency_index: 0.9 },
    metrics_error: null,
    events: [],
    ...over,
  } as unknown as TaskOut;
}

const item = (t: TaskOut, kind: 'start' | 'end' | 'fault' | 'event', at: number, label: string, detail: Record<string, unknown> = {}) => ({
  at: iso(at),
  t_session_s: at - 5,
  task_id: t.id,
  phase_index: t.phase_index,
  task_index: t.task_index,
  attempt: t.attempt,
  kind,
  label,
  detail,
});

function makeReport(): SessionReport {
  const practice = task({ id: 'p', kind: 'practice', passed: null, started_at: iso(5) });
  const t1 = task({ id: 't1', started_at: iso(40) });
  const t2a = task({ id: 't2a', task_index: 1, status: 'aborted', fault_reason: 'paused by therapist', passed: null, duration_s: 8, started_at: iso(80) });
  const t2b = task({ id: 't2b', task_index: 1, attempt: 2, started_at: iso(120), passed: false, metrics: { ...t1.metrics, score: 55.25 } });
  const t3 = task({ id: 't3', task_index: 2, status: 'aborted', fault_reason: 'fault: velocity limit exceeded', passed: null, duration_s: 3, started_at: iso(160) });
  return {
    session: {
      id: 'sess-1',
      subject_id: 4,
      rig_id: 1,
      protocol_name: 'quick-demo',
      status: 'completed',
      position_limits: {},
      created_at: iso(0),
      started_at: iso(2),
      ended_at: iso(200),
      interrupted_at: null,
      status_reason: null,
      notes: null,
      task_count: 5,
      mean_score: 67.6,
    },
    subject_code: 'S-042',
    therapist: 'Dana Therapist',
    protocol: { name: 'quick-demo' },
    phases: [
      {
        phase_index: 0,
        name: 'Assisted',
        mode: 'active-assisted',
        direction: 'left-to-right',
        pattern: 'bimanual',
        task_count: 3,
        attempts: [practice, t1, t2a, t2b, t3],
        effect: null,
        effect_note: 'needs more',
      },
    ],
    summary: { n_attempts: 5, n_practice: 1, n_task_attempts: 4, n_passed: 1, n_failed: 1, n_aborted: 2, mean_score: 67.6, duration_s: 71 },
    timeline: [
      item(practice, 'start', 5, 'Practice 1 started'),
      item(practice, 'event', 5, 'Practice 1: task_start'),
      item(practice, 'end', 25, 'Practice 1 ended'),
      item(t1, 'start', 40, 'Task 1 started'),
      item(t1, 'end', 60, 'Task 1 ended — score 80.0'),
      item(t2a, 'start', 80, 'Task 2 started'),
      item(t2a, 'fault', 88, 'Task 2 aborted: paused by therapist', { status: 'aborted', fault_reason: 'paused by therapist' }),
      item(t2b, 'start', 120, 'Task 2 (attempt 2) started'),
      item(t2b, 'end', 140, 'Task 2 (attempt 2) ended — score 55.2'),
      item(t3, 'start', 160, 'Task 3 started'),
      item(t3, 'fault', 163, 'Task 3 aborted: fault: velocity limit exceeded', { status: 'aborted', fault_reason: 'fault: velocity limit exceeded' }),
    ],
  } as unknown as SessionReport;
}

describe('timelineSentences', () => {
  it('tells the session in words: starts, results, pause, resume, fault, end', () => {
    const sentences = timelineSentences(makeReport()).map((s) => s.text);
    expect(sentences).toEqual([
      'Session started',
      'Practice 1 started',
      'Practice 1 ended — score 80.0',
      'Task 1 started',
      'Task 1 ended — score 80.0 (passed)',
      'Task 2 started',
      'Paused by the therapist — Task 2 stopped',
      'Resumed — Task 2 (attempt 2) started',
      'Task 2 (attempt 2) ended — score 55.3 (below 60)',
      'Task 3 started',
      'Fault: velocity limit exceeded — Task 3 stopped',
      'Session completed',
    ]);
    const times = timelineSentences(makeReport()).map((s) => s.t_s);
    expect(times[0]).toBe(-3); // the session started 3 s before its first task
    expect(times[1]).toBe(0);
  });

  it('words a stop and a pause with a reason', () => {
    const r = makeReport();
    const f = r.timeline[6]!;
    f.detail = { fault_reason: 'stopped by therapist' };
    expect(timelineSentences(r).map((s) => s.text)).toContain('Stopped by the therapist — Task 2 stopped');
    f.detail = { fault_reason: 'paused: the training view lost its connection' };
    expect(timelineSentences(r).map((s) => s.text)).toContain('Paused (the training view lost its connection) — Task 2 stopped');
  });
});

describe('timelineSentences with phases', () => {
  it('names the phase when there are several; the session start opens and its end closes the list', () => {
    const r = makeReport();
    r.phases.push({ ...r.phases[0]!, phase_index: 1, name: 'Resisted', attempts: [] });
    r.session.ended_at = iso(100); // an end reported before the last tasks (a late upload)
    const texts = timelineSentences(r).map((s) => s.text);
    expect(texts).toContain('Resumed — Task 2 (attempt 2) of phase 1 started');
    expect(texts[0]).toBe('Session started');
    expect(texts[texts.length - 1]).toBe('Session completed');
    expect(texts.indexOf('Task 3 of phase 1 started')).toBeGreaterThan(texts.indexOf('Task 1 of phase 1 started'));
  });
});

describe('PrintTrajectory', () => {
  it('draws from the first to the last sample with x ticks up to the task length', () => {
    const n = 401;
    const t = Array.from({ length: n }, (_, i) => (i * 19.999) / (n - 1));
    const cols = { t_s: t, theta_upper_deg: t.map((v) => v + 2), theta_lower_deg: t.map((v) => v - 2), theta_1_deg: t, theta_2_deg: t };
    render(<PrintTrajectory task={task({ id: 'x' })} columns={cols} />);
    const ticks = screen.getAllByTestId('print-x-tick').map((e) => Number(e.textContent));
    expect(ticks[0]).toBe(0);
    expect(ticks[ticks.length - 1]).toBe(20);
    expect(screen.getByTestId('print-trajectory').textContent).toContain('from 0.0 s to 20.0 s (task length 20.0 s)');
    expect(niceStep(20, 10)).toBe(2);
  });
});

describe('SessionReportPage', () => {
  it('links the subject page and the console, offers exports and per-task samples, names the therapist', async () => {
    const report = makeReport();
    vi.stubGlobal(
      'fetch',
      vi.fn(async (input: Request | string) => {
        const url = new URL(typeof input === 'string' ? input : input.url, 'http://localhost:5173');
        const json = (body: unknown) => new Response(JSON.stringify(body), { status: 200, headers: { 'Content-Type': 'application/json' } });
        if (url.pathname === '/api/v1/sessions/sess-1/report') return json(report);
        if (url.pathname === '/api/v1/subjects/4') return json({ id: 4, code: 'S-042', year_of_birth: 1961, sex: 'female', impaired_side: 'left', diagnosis: 'stroke' });
        if (url.pathname.endsWith('/samples')) return json({ n: 2, columns: { t_s: [0, 20], theta_upper_deg: [2, 2], theta_lower_deg: [-2, -2], theta_1_deg: [0, 0], theta_2_deg: [0, 0] } });
        return new Response('{}', { status: 404 });
      }),
    );
    render(
      <MemoryRouter initialEntries={['/sessions/sess-1/report']}>
        <Routes>
          <Route path="/sessions/:id/report" element={<SessionReportPage />} />
        </Routes>
      </MemoryRouter>,
    );
    await screen.findByTestId('session-report');
    expect(screen.getByTestId('report-subject-link').getAttribute('href')).toBe('/subjects/4');
    expect(screen.getByTestId('report-console-link').getAttribute('href')).toBe('/console?subject=4');
    expect(screen.getByTestId('report-therapist').textContent).toBe('Dana Therapist');
    expect(screen.getByTestId('report-protocol').textContent).toBe('quick-demo');
    expect(await screen.findByText(/born 1961 · female · impaired side: left · diagnosis: stroke/)).toBeTruthy();
    expect(screen.getByTestId('export-zip')).toBeTruthy();
    const rows = screen.getAllByTestId('attempt-row');
    expect(rows).toHaveLength(5);
    // A stopped attempt is not graded: "—", not the score of its partial trace.
    expect(within(rows[2]!).getByTestId('attempt-score').textContent).toBe('—');
    expect(within(rows[1]!).getByTestId('attempt-score').textContent).toBe('80.0');
    const link = within(rows[1]!).getByTestId('samples-csv');
    expect(link.getAttribute('href')).toBe('/api/v1/tasks/t1/samples.csv');
    // Labels are words first with the symbol second; no paper citations in headings.
    const headers = within(screen.getAllByTestId('attempt-table')[0]!).getAllByRole('columnheader').map((h) => h.textContent ?? '');
    expect(headers.some((h) => h.startsWith('Mean band error (θ̄)'))).toBe(true);
    expect(document.body.textContent).not.toMatch(/\[(LI|KIM|LI13)\]/);
    expect(screen.getByTestId('timeline').textContent).toContain('Resumed — Task 2 (attempt 2) started');
    expect((await screen.findAllByTestId('print-trajectory')).length).toBeGreaterThan(0);
  });
});
