import { fireEvent, render, screen, waitFor, within } from '@testing-library/react';
import { MemoryRouter } from 'react-router';
import { afterEach, describe, expect, it, vi } from 'vitest';

import { jsonResponse } from '../test/fakeBackend';
import { AuditPage, auditQuery, detailLines, localToIso } from './AuditPage';

afterEach(() => {
  vi.unstubAllGlobals();
  vi.restoreAllMocks();
});

function event(id: number, action: string, extra: Record<string, unknown> = {}) {
  return {
    id,
    at: '2026-06-01T09:00:00Z',
    user_id: 2,
    actor_email: 'ther@clinic.test',
    actor_role: 'therapist',
    address: '10.0.0.7',
    action,
    entity: 'subject',
    entity_id: '3',
    detail: null,
    hash: 'ab'.repeat(32),
    ...extra,
  };
}

/** A fake backend that sees full URLs (the query string matters here). */
function stubAudit(answer: (url: URL) => Response): URL[] {
  const seen: URL[] = [];
  vi.stubGlobal(
    'fetch',
    vi.fn(async (input: Request | string) => {
      // The generated client sends a Request; a download fetches a same-origin path.
      const url = new URL(typeof input === 'string' ? input : input.url, 'http://localhost');
      seen.push(url);
      return answer(url);
    }),
  );
  return seen;
}

function renderPage() {
  render(
    <MemoryRouter>
      <AuditPage />
    </MemoryRouter>,
  );
}

describe('AuditPage', () => {
  it('lists who did what to which record, with a range-of-motion change as before → after', async () => {
    stubAudit(() =>
      jsonResponse(200, {
        items: [
          event(9, 'subject.update', {
            detail: { fields: ['rom_left_max_deg'], changes: { rom_left_max_deg: { from: 90, to: 110 } } },
          }),
          event(8, 'auth.login_failed', {
            user_id: null,
            actor_email: null,
            actor_role: null,
            entity: 'user',
            entity_id: null,
            detail: { email: 'who@clinic.test', reason: 'wrong_password' },
          }),
        ],
        total: 2,
        page: 1,
        page_size: 50,
      }),
    );
    renderPage();
    const update = await screen.findByTestId('audit-row-9');
    expect(within(update).getByTestId('audit-who').textContent).toContain('ther@clinic.test');
    expect(within(update).getByTestId('audit-who').textContent).toContain('therapist');
    expect(within(update).getByTestId('audit-record').textContent).toBe('subject 3');
    expect(within(update).getByTestId('audit-detail').textContent).toBe('rom_left_max_deg: 90 → 110');
    expect(within(update).getByText('10.0.0.7')).toBeTruthy();
    const failed = screen.getByTestId('audit-row-8');
    expect(within(failed).getByTestId('audit-who').textContent).toBe('—');
    expect(within(failed).getByTestId('audit-detail').textContent).toContain('email: who@clinic.test');
    expect(screen.getByTestId('audit-count').textContent).toBe('2 entries, newest first.');
  });

  it('sends the filters and pages through the results', async () => {
    const seen = stubAudit((url) =>
      jsonResponse(200, {
        items: [event(url.searchParams.get('page') === '2' ? 1 : 51, 'subject.view')],
        total: 51,
        page: Number(url.searchParams.get('page') ?? 1),
        page_size: 50,
      }),
    );
    renderPage();
    await screen.findByTestId('audit-row-51');
    fireEvent.change(screen.getByTestId('audit-actor'), { target: { value: ' ther@ ' } });
    fireEvent.change(screen.getByTestId('audit-action'), { target: { value: 'export' } });
    fireEvent.change(screen.getByTestId('audit-entity'), { target: { value: 'session' } });
    fireEvent.change(screen.getByTestId('audit-entity-id'), { target: { value: 'abc' } });
    fireEvent.change(screen.getByTestId('audit-since'), { target: { value: '2026-06-01T08:00' } });
    fireEvent.click(screen.getByTestId('audit-apply'));
    await waitFor(() => expect(seen).toHaveLength(2));
    const query = seen[1]!.searchParams;
    expect(query.get('actor')).toBe('ther@');
    expect(query.get('action')).toBe('export');
    expect(query.get('entity')).toBe('session');
    expect(query.get('entity_id')).toBe('abc');
    expect(query.get('since')).toBe(new Date('2026-06-01T08:00').toISOString());
    expect(query.get('until')).toBeNull();
    expect(query.get('page')).toBe('1');
    expect(screen.getByTestId('audit-page-of').textContent).toBe('Page 1 of 2');
    fireEvent.click(screen.getByTestId('audit-next'));
    await screen.findByTestId('audit-row-1');
    expect(seen[2]!.searchParams.get('page')).toBe('2');
    expect(seen[2]!.searchParams.get('action')).toBe('export');
    expect((screen.getByTestId('audit-next') as HTMLButtonElement).disabled).toBe(true);
  });

  it('refuses a time range that ends before it starts, without asking the server', async () => {
    const seen = stubAudit(() => jsonResponse(200, { items: [], total: 0, page: 1, page_size: 50 }));
    renderPage();
    await screen.findByText('No entries match.');
    fireEvent.change(screen.getByTestId('audit-since'), { target: { value: '2026-06-02T08:00' } });
    fireEvent.change(screen.getByTestId('audit-until'), { target: { value: '2026-06-01T08:00' } });
    fireEvent.click(screen.getByTestId('audit-apply'));
    expect(screen.getByTestId('audit-error').textContent).toBe('To: must be after From.');
    expect(seen).toHaveLength(1);
  });

  it('says plainly when the list may not be read', async () => {
    stubAudit(() =>
      jsonResponse(403, { error: { status: 403, code: 'forbidden', message: 'This action needs the role admin', fields: {} } }),
    );
    renderPage();
    expect((await screen.findByTestId('audit-error')).textContent).toBe('This action needs the role admin');
  });

  it('exports the filtered list as CSV', async () => {
    const seen = stubAudit((url) =>
      url.pathname === '/api/v1/audit.csv'
        ? new Response('id,at\n1,x\n', {
            status: 200,
            headers: { 'Content-Type': 'text/csv', 'Content-Disposition': 'attachment; filename="audit.csv"' },
          })
        : jsonResponse(200, { items: [], total: 0, page: 1, page_size: 50 }),
    );
    const created = vi.spyOn(URL, 'createObjectURL').mockImplementation(() => 'blob:x');
    vi.spyOn(URL, 'revokeObjectURL').mockImplementation(() => {});
    renderPage();
    await screen.findByText('No entries match.');
    fireEvent.change(screen.getByTestId('audit-action'), { target: { value: 'auth' } });
    fireEvent.click(screen.getByTestId('audit-apply'));
    await waitFor(() => expect(seen).toHaveLength(2));
    fireEvent.click(screen.getByTestId('audit-export'));
    expect((await screen.findByTestId('audit-export-message')).textContent).toBe('Saved audit.csv.');
    const exported = seen.find((u) => u.pathname === '/api/v1/audit.csv');
    expect(exported?.searchParams.get('action')).toBe('auth');
    expect(created).toHaveBeenCalled();
  });
});

describe('audit helpers', () => {
  it('builds the query from the filled-in filters only', () => {
    expect(auditQuery({ actor: '', action: '', entity: '', entityId: '', since: '', until: '' })).toEqual({});
    expect(localToIso('not a date')).toBe('');
  });

  it('writes changes and other details as lines', () => {
    expect(detailLines(null)).toEqual([]);
    expect(detailLines({ role: { from: 'therapist', to: 'admin' }, sessions_revoked: 2 })).toEqual([
      'role: therapist → admin',
      'sessions_revoked: 2',
    ]);
    expect(detailLines({ changes: { diagnosis: { from: null, to: 'stroke' } }, fields: ['diagnosis'] })).toEqual([
      'diagnosis: — → stroke',
    ]);
  });
});
