import { fireEvent, render, screen } from '@testing-library/react';
import { MemoryRouter } from 'react-router';
import { describe, expect, it, vi } from 'vitest';

import { CohortPage, parseIds } from './CohortPage';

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
  it('parses subject id lists and reports the rest', () => {
    expect(parseIds('3, 5 7;9')).toEqual({ ids: [3, 5, 7, 9], bad: [] });
    expect(parseIds('3, x, -1').bad).toEqual(['x', '-1']);
  });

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
    fireEvent.click(await screen.findByTestId('cohort-compare'));
    expect((await screen.findByTestId('ranksum-p')).textContent).toBe('—');
    expect(screen.getByTestId('ranksum-row').textContent).toContain('at least 2 subjects');
    expect(document.body.textContent).not.toContain('NaN');
  });

  it('asks for both groups before calling the server', async () => {
    const fetchMock = vi.fn(async () => json({ groups: [] }));
    vi.stubGlobal('fetch', fetchMock);
    render(
      <MemoryRouter initialEntries={['/cohorts']}>
        <CohortPage />
      </MemoryRouter>,
    );
    fireEvent.click(await screen.findByTestId('cohort-compare'));
    expect((await screen.findByTestId('cohort-error')).textContent).toBe('Choose group A.');
    expect(fetchMock).toHaveBeenCalledTimes(1); // only the group list
  });
});
