import { fireEvent, render, screen, waitFor, within } from '@testing-library/react';
import { MemoryRouter } from 'react-router';
import { afterEach, describe, expect, it, vi } from 'vitest';

import { jsonResponse, stubFetch } from '../test/fakeBackend';
import { RigsPage } from './RigsPage';

afterEach(() => {
  vi.unstubAllGlobals();
});

function token(id: number, name: string, extra: Record<string, unknown> = {}) {
  return { rig_id: id, rig_name: name, active: true, issued_at: '2026-06-01T09:00:00Z', last_used_at: null, revoked_at: null, assigned_subjects: 0, ...extra };
}

function renderPage() {
  render(
    <MemoryRouter>
      <RigsPage />
    </MemoryRouter>,
  );
}

describe('RigsPage', () => {
  it('lists each token with its state and last use', async () => {
    stubFetch((req) =>
      req.path === '/api/v1/rigs/tokens'
        ? jsonResponse(200, [
            token(1, 'rig-a', { last_used_at: '2026-06-01T10:00:00Z', assigned_subjects: 2 }),
            token(2, 'rig-b', { active: false, revoked_at: '2026-06-02T08:00:00Z' }),
          ])
        : undefined,
    );
    renderPage();
    const a = await screen.findByTestId('rig-row-rig-a');
    expect(within(a).getByTestId('rig-token-state').textContent).toBe('Active');
    expect(within(a).getByTestId('rig-last-used').textContent).not.toBe('Never');
    expect(within(a).getByText('2')).toBeTruthy();
    const b = screen.getByTestId('rig-row-rig-b');
    expect(within(b).getByTestId('rig-token-state').textContent).toContain('Revoked');
    expect(within(b).getByTestId('rig-last-used').textContent).toBe('Never');
    expect((within(b).getByTestId('rig-revoke') as HTMLButtonElement).disabled).toBe(true);
    expect(within(b).getByTestId('rig-rotate').textContent).toBe('Issue new token');
  });

  it('rotates after a confirm step and shows the new token once with Copy', async () => {
    const writeText = vi.fn(async () => {});
    Object.defineProperty(navigator, 'clipboard', { value: { writeText }, configurable: true });
    const seen = stubFetch((req) => {
      if (req.path === '/api/v1/rigs/tokens') return jsonResponse(200, [token(1, 'rig-a')]);
      if (req.path === '/api/v1/rigs/1/token/rotate') return jsonResponse(200, { ...token(1, 'rig-a'), token: 'rig_NewSecret123' });
      return undefined;
    });
    renderPage();
    const row = await screen.findByTestId('rig-row-rig-a');
    fireEvent.click(within(row).getByTestId('rig-rotate'));
    // Cancel changes nothing.
    fireEvent.click(screen.getByTestId('dialog-cancel'));
    expect(seen.filter((r) => r.method === 'POST')).toHaveLength(0);
    fireEvent.click(within(row).getByTestId('rig-rotate'));
    fireEvent.click(screen.getByTestId('confirm-rotate-ok'));
    const box = await screen.findByTestId('rig-new-token');
    expect(within(box).getByTestId('rig-new-token-value').textContent).toBe('rig_NewSecret123');
    fireEvent.click(within(box).getByTestId('rig-new-token-copy'));
    await waitFor(() => expect(writeText).toHaveBeenCalledWith('rig_NewSecret123'));
    expect((await within(box).findByTestId('rig-new-token-copy')).textContent).toBe('Copied');
    fireEvent.click(within(box).getByTestId('rig-new-token-done'));
    expect(screen.queryByTestId('rig-new-token')).toBeNull();
    expect(screen.queryByText('rig_NewSecret123')).toBeNull();
  });

  it('revokes after a confirm step and says what it means', async () => {
    let active = true;
    const seen = stubFetch((req) => {
      if (req.path === '/api/v1/rigs/tokens') return jsonResponse(200, [token(1, 'rig-a', active ? {} : { active: false, revoked_at: '2026-06-02T08:00:00Z' })]);
      if (req.path === '/api/v1/rigs/1/token/revoke') {
        active = false;
        return jsonResponse(200, token(1, 'rig-a', { active: false, revoked_at: '2026-06-02T08:00:00Z' }));
      }
      return undefined;
    });
    renderPage();
    const row = await screen.findByTestId('rig-row-rig-a');
    fireEvent.click(within(row).getByTestId('rig-revoke'));
    fireEvent.click(screen.getByTestId('confirm-revoke-ok'));
    expect((await screen.findByTestId('rigs-status')).textContent).toContain('revoked');
    await waitFor(() => expect(within(screen.getByTestId('rig-row-rig-a')).getByTestId('rig-token-state').textContent).toContain('Revoked'));
    expect(seen.map((r) => `${r.method} ${r.path}`)).toContain('POST /api/v1/rigs/1/token/revoke');
  });

  it('assigns a subject by code and removes it again', async () => {
    let assigned: { rig_id: number; subject_id: number; subject_code: string; assigned_at: string }[] = [];
    const seen = stubFetch((req) => {
      if (req.path === '/api/v1/rigs/tokens') return jsonResponse(200, [token(1, 'rig-a', { assigned_subjects: assigned.length })]);
      if (req.path === '/api/v1/rigs/1/subjects') return jsonResponse(200, assigned);
      if (req.path === '/api/v1/subjects') return jsonResponse(200, { items: [{ id: 7, code: 'PT-07' }, { id: 8, code: 'PT-070' }], total: 2, page: 1, page_size: 100 });
      if (req.path === '/api/v1/rigs/1/subjects/7' && req.method === 'PUT') {
        assigned = [{ rig_id: 1, subject_id: 7, subject_code: 'PT-07', assigned_at: '2026-06-01T09:00:00Z' }];
        return jsonResponse(201, assigned[0]);
      }
      if (req.path === '/api/v1/rigs/1/subjects/7' && req.method === 'DELETE') {
        assigned = [];
        return jsonResponse(204, null);
      }
      return undefined;
    });
    renderPage();
    const row = await screen.findByTestId('rig-row-rig-a');
    fireEvent.click(within(row).getByTestId('rig-subjects'));
    const box = await screen.findByTestId('rig-subjects-rig-a');
    await within(box).findByTestId('rig-subjects-empty');
    fireEvent.change(within(box).getByTestId('rig-assign-code'), { target: { value: 'NOPE' } });
    fireEvent.click(within(box).getByTestId('rig-assign-submit'));
    expect((await within(box).findByTestId('rig-subjects-error')).textContent).toContain('no active subject with the code NOPE');
    fireEvent.change(within(box).getByTestId('rig-assign-code'), { target: { value: 'pt-07' } });
    fireEvent.click(within(box).getByTestId('rig-assign-submit'));
    await within(box).findByTestId('rig-subjects-list');
    expect(seen.map((r) => `${r.method} ${r.path}`)).toContain('PUT /api/v1/rigs/1/subjects/7');
    await waitFor(() => expect(within(screen.getByTestId('rig-row-rig-a')).getByTestId('rig-assigned-count').textContent).toBe('1'));
    fireEvent.click(within(box).getByTestId('rig-unassign-PT-07'));
    await within(box).findByTestId('rig-subjects-empty');
    expect(seen.map((r) => `${r.method} ${r.path}`)).toContain('DELETE /api/v1/rigs/1/subjects/7');
  });

  it('says why a refused rotation was refused', async () => {
    stubFetch((req) => {
      if (req.path === '/api/v1/rigs/tokens') return jsonResponse(200, [token(1, 'rig-a')]);
      if (req.path === '/api/v1/rigs/1/token/rotate') return jsonResponse(404, { error: { status: 404, code: 'not_found', message: 'Rig 1 not found' } });
      return undefined;
    });
    renderPage();
    const row = await screen.findByTestId('rig-row-rig-a');
    fireEvent.click(within(row).getByTestId('rig-rotate'));
    fireEvent.click(screen.getByTestId('confirm-rotate-ok'));
    expect((await screen.findByTestId('rig-row-error')).textContent).toBe('Rig 1 not found');
    expect(screen.queryByTestId('rig-new-token')).toBeNull();
  });
});
