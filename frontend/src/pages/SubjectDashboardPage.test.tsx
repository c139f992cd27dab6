import { fireEvent, render, screen, waitFor, within } from '@testing-library/react';
import { MemoryRouter, Route, Routes } from 'react-router';
import { afterEach, describe, expect, it, vi } from 'vitest';

import { AuthContext } from '../auth';
import type { Me } from '../api/client';
import { SubjectDashboardPage, romRange } from './SubjectDashboardPage';

const json = (body: unknown, status = 200) => new Response(JSON.stringify(body), { status, headers: { 'Content-Type': 'application/json' } });

const SUBJECT = {
  id: 7,
  code: 'S-007',
  group_label: 'robot',
  year_of_birth: 1961,
  sex: 'female',
  impaired_side: 'left',
  dominant_hand: 'right',
  diagnosis: null,
  height_cm: null,
  weight_kg: null,
  notes: null,
  rom_left_min_deg: -20,
  rom_left_max_deg: 60,
  rom_right_min_deg: null,
  rom_right_max_deg: null,
  archived_at: null,
  created_at: '2026-01-01T00:00:00Z',
  updated_at: '2026-01-01T00:00:00Z',
};
const METRICS = [
  { key: 'score', label: 'Score', unit: '', better: 'higher' },
  { key: 'theta_bar_deg', label: 'Mean band error (θ̄)', unit: '°', better: 'lower' },
];
function session(i: number) {
  return {
    session_id: `sess-${i}`,
    session_number: i,
    created_at: `2026-02-${String(i).padStart(2, '0')}T09:00:00Z`,
    started_at: `2026-02-${String(i).padStart(2, '0')}T09:00:00Z`,
    status: 'completed',
    protocol_name: 'standard',
    n_tasks: 14,
    values: { score: 60 + i, theta_bar_deg: 2 - i * 0.05 },
  };
}
const PROGRESS = {
  subject_id: 7,
  subject_code: 'S-007',
  filters: { mode: null, direction: null, pattern: null },
  available: { mode: ['active-assisted'], direction: ['left-to-right'], pattern: ['bimanual'] },
  metrics: METRICS,
  sessions: Array.from({ length: 24 }, (_x, i) => session(i + 1)),
  tasks: [],
  trends: [{ metric: 'score', n_sessions: 24, slope: 1, intercept: 60, first_session: 1, last_session: 24, fitted_first: 61, fitted_last: 84, relative_improvement_pct: 37.7, note: null }],
  phase_effects: [],
  phase_summary: [],
  definition: "Each session's value is the mean over its completed tasks.",
  note: null,
};
const SESSIONS = [
  { id: 'sess-1', subject_id: 7, rig_id: 1, protocol_name: 'standard', status: 'completed', position_limits: {}, created_at: '2026-02-01T09:00:00Z', started_at: '2026-02-01T09:00:00Z', ended_at: null, notes: null, task_count: 14, mean_score: 61.25 },
  { id: 'sess-new', subject_id: 7, rig_id: 1, protocol_name: 'standard', status: 'scheduled', position_limits: {}, created_at: '2026-03-01T09:00:00Z', started_at: null, ended_at: null, notes: null, task_count: 0, mean_score: null },
];
const ASSESSMENTS = {
  subject_id: 7,
  items: [],
  comparison: {
    pre_date: '2026-01-02',
    post_date: '2026-03-02',
    note: null,
    rows: [
      { key: 'fma_total', group: 'fugl_meyer', label: 'Fugl-Meyer UE motor total (A–D)', unit: 'points', pre: 31, post: 38, difference: 7, percent: 22.6, note: null, max_points: 66, pre_missing: 0, post_missing: 0 },
      { key: 'fma:C', group: 'fugl_meyer', label: 'C. Hand', unit: 'points', pre: 4, post: 9, difference: 5, percent: 125, note: 'partial: 2 items not scored before', max_points: 14, pre_missing: 2, post_missing: 0 },
    ],
  },
  rom_history: [],
  current_rom: { rom_left_min_deg: -20, rom_left_max_deg: 60, rom_right_min_deg: null, rom_right_max_deg: null },
};
const ME: Me = { id: 3, email: 'ana@clinic.test', full_name: 'Ana Therapist', role: 'therapist' } as Me;

const posted: unknown[] = [];

function mockApi() {
  const calls: string[] = [];
  vi.stubGlobal(
    'fetch',
    vi.fn(async (request: Request) => {
      const path = new URL(request.url).pathname;
      calls.push(path);
      if (request.method === 'POST' && path.endsWith('/subjects/7/assessments')) {
        posted.push(await request.json());
        return json({}, 201);
      }
      if (path.endsWith('/subjects/7')) return json(SUBJECT);
      if (path.endsWith('/subjects/7/progress')) return json(PROGRESS);
      if (path.endsWith('/subjects/7/sessions')) return json(SESSIONS);
      if (path.endsWith('/subjects/7/assessments')) return json(ASSESSMENTS);
      return json({ error: { status: 404, code: 'not_found', message: 'Not found', fields: {} } }, 404);
    }),
  );
  return calls;
}

function renderPage() {
  const auth = { state: { status: 'signed-in' as const, user: ME }, signedIn: () => {}, signOut: async () => {}, refresh: async () => {} };
  return render(
    <AuthContext.Provider value={auth as never}>
      <MemoryRouter initialEntries={['/subjects/7']}>
        <Routes>
          <Route path="/subjects/:id" element={<SubjectDashboardPage />} />
        </Routes>
      </MemoryRouter>
    </AuthContext.Provider>,
  );
}

afterEach(() => vi.unstubAllGlobals());

describe('subject page', () => {
  it('shows the code, details, a start-session link and every session linking to its report', async () => {
    const calls = mockApi();
    renderPage();
    expect((await screen.findByTestId('subject-heading', {}, { timeout: 5000 })).textContent).toBe('S-007');
    const details = screen.getByTestId('subject-details');
    expect(details.textContent).toContain('robot');
    expect(details.textContent).toContain('1961');
    expect(details.textContent).toContain('Female');
    expect(screen.getByTestId('detail-rom-left').textContent).toBe('−20° to 60° (80° span)'.replace('−', '-'));
    expect(screen.getByTestId('detail-rom-right').textContent).toBe('not set');
    expect(screen.getByTestId('start-session').getAttribute('href')).toBe('/console?subject=7');
    expect(screen.getByTestId('edit-subject').getAttribute('href')).toBe('/subjects/7/edit');

    await waitFor(() => expect(screen.getAllByTestId('session-row')).toHaveLength(2), { timeout: 5000 });
    const rows = screen.getAllByTestId('session-row');
    // Newest first, a not-yet-run session included, each opening its report.
    expect(rows[0]?.textContent).toContain('Not started');
    expect(within(rows[0] as HTMLElement).getByTestId('session-report-link').getAttribute('href')).toBe('/sessions/sess-new/report');
    expect(rows[1]?.textContent).toContain('61.3');

    // Charts for every metric, from one progress answer: no request per session.
    await screen.findByTestId('trend-charts', {}, { timeout: 5000 });
    expect(screen.getByTestId('trend-chart-score')).toBeTruthy();
    expect(calls.filter((p) => p.includes('/progress'))).toHaveLength(1);
    expect(calls.filter((p) => p.includes('/sessions/'))).toHaveLength(0);
    // Plain headings, no paper citations.
    expect(document.body.textContent).not.toMatch(/\[KIM\]|\[LI\]/);
    expect(document.body.textContent).toContain('Trend across sessions');
    expect(document.body.textContent).toContain('First vs last task of a phase');
  }, 20_000);

  it('shows Fugl-Meyer totals as whole points per item group and records items, not a typed total', async () => {
    mockApi();
    renderPage();
    const table = await screen.findByTestId('comparison-table', {}, { timeout: 5000 });
    const cells = within(table).getAllByRole('cell').map((c) => c.textContent);
    expect(cells.slice(0, 3)).toEqual(['31', '38', '+7']);
    // Per item group, a partial one said so.
    expect(screen.getByTestId('comparison-fma:C').textContent).toContain('partial: 2 items not scored before');
    expect(screen.getByTestId('comparison-fma:C').textContent).toContain('of 14');
    fireEvent.click(screen.getByTestId('assessment-new'));
    expect((screen.getByTestId('assessment-assessor') as HTMLInputElement).value).toBe('Ana Therapist');
    // No total to type: the items are scored and the server adds them up.
    expect(screen.queryByTestId('assessment-fma')).toBeNull();
    fireEvent.click(screen.getByTestId('fma-c_mass_flexion-1'));
    fireEvent.change(screen.getByRole('combobox', { name: 'elbow flexors, right' }), { target: { value: '1+' } });
    posted.length = 0;
    fireEvent.click(screen.getByTestId('assessment-save'));
    await waitFor(() => expect(posted).toHaveLength(1), { timeout: 5000 });
    expect(posted[0]).toMatchObject({
      fma_items: { c_mass_flexion: 1 },
      fma_total: null,
      ashworth: [{ muscle_group: 'elbow flexors', side: 'right', grade: '1+' }],
    });
  }, 20_000);

  it('says so when the subject does not exist', async () => {
    mockApi();
    render(
      <MemoryRouter initialEntries={['/subjects/99']}>
        <Routes>
          <Route path="/subjects/:id" element={<SubjectDashboardPage />} />
        </Routes>
      </MemoryRouter>,
    );
    expect((await screen.findByTestId('progress-error', {}, { timeout: 5000 })).textContent).toBe('Subject not found.');
  }, 20_000);

  it('writes a range of motion in degrees', () => {
    expect(romRange(null, 40)).toBe('not set');
    expect(romRange(0, 90)).toBe('0° to 90° (90° span)');
  });
});
