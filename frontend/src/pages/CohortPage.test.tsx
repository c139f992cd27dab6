import { fireEvent, render, screen, waitFor } from '@testing-library/react';
import { MemoryRouter } from 'react-router';
import { describe, expect, it, vi } from 'vitest';

import { CohortPage, parseCodes } from './CohortPage';

const json = (body: unknown, status = 200) => new Response(JSON.stringify(body), { status, headers: { 'Content-Type': 'application/json' } });

const SMALL = {
  metric: 'score',
  basis: 'improvement',
  basis_description: 'relative improvement I',
  filters: { mode: null, direction: null, pattern: null },
  alpha: 0.05,
  groups: [
    { name: 'A', label: 'robot', subject_ids: [1], values: [12.5], summary: { n: 1, mean: 12.5, sd: null, median: 12.5, q1: 12.5, q3: 12.5, min: 12.5, max: 12.5 } },
    { name: 'B', label: 'control', subject_ids: [2], values: [], summary: { n: 0, mean: null, sd: null, median: null, q1: null, q3: null, min: null, max: null } },
  ],
  subjects: [],
  rank_sum: { statistic: null, pvalue: null, exact: null, n_a: 1, n_b: 0, z: null, significant: null, note: 'groups need at least 2 subjects with a value each (A has 1, B has 0)' },
  paired: [],
  hotelling: [],
  notes: ['Group B: 1 of 1 subject(s) have no value (too few sessions) and are left out.'],
};

describe('cohort page', () => {
  it('reads code lists once each, ignoring case and separators', () => {
    expect(parseCodes('ROB-1, rob-2  ROB-1;CON-3')).toEqual(['ROB-1', 'rob-2', 'CON-3']);
    expect(parseCodes('rob-1 ROB-1')).toEqual(['rob-1']);
    expect(parseCodes(null)).toEqual([]);
    expect(parseCodes(' , ')).toEqual([]);
  });

  it('picks the explicit list by subject code, refuses an unknown code, and sends codes (never ids)', async () => {
    const SUBJECTS = [
      { id: 11, code: 'ROB-0' },
      { id: 12, code: 'ROB-1' },
      { id: 21, code: 'CON-0' },
    ];
    const compareQueries: URLSearchParams[] = [];
    vi.stubGlobal(
      'fetch',
      vi.fn(async (request: Request) => {
        const url = new URL(request.url);
        if (url.pathname.endsWith('/cohorts/groups')) return json({ groups: [{ label: 'control', n_subjects: 1 }] });
        if (url.pathname.endsWith('/subjects')) {
          const q = (url.searchParams.get('q') ?? '').toLowerCase();
          const items = SUBJECTS.filter((s) => s.code.toLowerCase().includes(q));
          return json({ items, total: items.length, page: 1, page_size: 25 });
        }
        if (url.pathname.endsWith('/cohorts/compare')) {
          compareQueries.push(url.searchParams);
          return json(SMALL);
        }
        return json({ error: { status: 404, code: 'not_found', message: 'no', fields: {} } }, 404);
      }),
    );
    render(
      <MemoryRouter initialEntries={['/cohorts?a_by=codes&b_group=control']}>
        <CohortPage />
      </MemoryRouter>,
    );
    const input = await screen.findByTestId('group-a-code-input', {}, { timeout: 5000 });
    fireEvent.change(input, { target: { value: 'rob-0' } });
    fireEvent.click(screen.getByTestId('group-a-code-add'));
    // The stored spelling is kept.
    expect((await screen.findByTestId('group-a-chip', {}, { timeout: 5000 })).textContent).toContain('ROB-0');

    fireEvent.change(input, { target: { value: 'XYZ' } });
    fireEvent.click(screen.getByTestId('group-a-code-add'));
    expect((await screen.findByTestId('group-a-codes-error', {}, { timeout: 5000 })).textContent).toBe('Unknown subject code XYZ');
    expect(screen.getAllByTestId('group-a-chip')).toHaveLength(1);

    fireEvent.change(input, { target: { value: 'ROB-1' } });
    fireEvent.click(screen.getByTestId('group-a-code-add'));
    await waitFor(() => expect(screen.getAllByTestId('group-a-chip')).toHaveLength(2), { timeout: 5000 });
    expect(screen.queryByTestId('group-a-codes-error')).toBeNull();

    fireEvent.click(screen.getByTestId('cohort-compare'));
    await screen.findByTestId('cohort-result', {}, { timeout: 5000 });
    const sent = compareQueries[0];
    expect(sent?.getAll('a_codes')).toEqual(['ROB-0', 'ROB-1']);
    expect(sent?.get('b_group')).toBe('control');
    expect(sent?.has('a_ids')).toBe(false);
  }, 20_000);

  it('shows the server naming an unknown code next to the group', async () => {
    vi.stubGlobal(
      'fetch',
      vi.fn(async (request: Request) => {
        const path = new URL(request.url).pathname;
        if (path.endsWith('/cohorts/groups')) return json({ groups: [] });
        return json({ error: { status: 422, code: 'validation_error', message: 'Group A: unknown subject code GONE', fields: { a_codes: 'Unknown subject code GONE' } } }, 422);
      }),
    );
    render(
      <MemoryRouter initialEntries={['/cohorts?a_by=codes&a_codes=GONE&b_by=codes&b_codes=CON-0']}>
        <CohortPage />
      </MemoryRouter>,
    );
    fireEvent.click(await screen.findByTestId('cohort-compare', {}, { timeout: 5000 }));
    expect((await screen.findByTestId('group-a-codes-error', {}, { timeout: 5000 })).textContent).toBe('Unknown subject code GONE');
  }, 20_000);

  it('shows the explanation, not a number, when a test cannot be computed', async () => {
    vi.stubGlobal(
      'fetch',
      vi.fn(async (request: Request) => {
        const path = new URL(request.url).pathname;
        if (path.endsWith('/cohorts/groups')) return json({ groups: [{ label: 'robot', n_subjects: 1 }, { label: 'control', n_subjects: 1 }] });
        if (path.endsWith('/cohorts/compare')) return json(SMALL);
        return json({ error: { status: 404, code: 'not_found', message: 'no', fields: {} } }, 404);
      }),
    );
    render(
      <MemoryRouter initialEntries={['/cohorts?a_group=robot&b_group=control']}>
        <CohortPage />
      </MemoryRouter>,
    );
    fireEvent.click(await screen.findByTestId('cohort-compare', {}, { timeout: 5000 }));
    expect((await screen.findByTestId('ranksum-p', {}, { timeout: 5000 })).textContent).toBe('—');
    expect(screen.getByTestId('ranksum-row').textContent).toContain('at least 2 subjects');
    expect(document.body.textContent).not.toContain('NaN');
  }, 20_000);

  it('asks for both groups before calling the server', async () => {
    const fetchMock = vi.fn(async () => json({ groups: [] }));
    vi.stubGlobal('fetch', fetchMock);
    render(
      <MemoryRouter initialEntries={['/cohorts']}>
        <CohortPage />
      </MemoryRouter>,
    );
    fireEvent.click(await screen.findByTestId('cohort-compare', {}, { timeout: 5000 }));
    expect((await screen.findByTestId('cohort-error', {}, { timeout: 5000 })).textContent).toBe('Choose group A.');
    expect(fetchMock).toHaveBeenCalledTimes(1); // only the group list
  }, 20_000);
});
