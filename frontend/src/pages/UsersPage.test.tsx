import { fireEvent, render, screen, waitFor, within } from '@testing-library/react';
import { MemoryRouter } from 'react-router';
import { afterEach, describe, expect, it, vi } from 'vitest';

import { AuthContext } from '../auth';
import { jsonResponse, stubFetch } from '../test/fakeBackend';
import { UsersPage, userErrorText } from './UsersPage';

afterEach(() => {
  vi.unstubAllGlobals();
});

const ADMIN = { id: 1, email: 'admin@clinic.test', full_name: 'Ada Admin', role: 'admin' as const, subject: null };

function user(id: number, email: string, role: 'admin' | 'therapist' | 'subject', extra: Record<string, unknown> = {}) {
  return { id, email, full_name: null, role, is_active: true, created_at: '2026-06-01T09:00:00Z', last_login_at: null, subject: null, must_change_password: false, ...extra };
}

function renderPage() {
  const auth = { state: { status: 'signed-in' as const, user: ADMIN }, signedIn: () => {}, signOut: async () => {}, refresh: async () => {} };
  render(
    <AuthContext.Provider value={auth}>
      <MemoryRouter>
        <UsersPage />
      </MemoryRouter>
    </AuthContext.Provider>,
  );
}

describe('UsersPage', () => {
  it('lists role, linked subject, active and last sign-in', async () => {
    stubFetch((req) =>
      req.path === '/api/v1/users'
        ? jsonResponse(200, [
            user(1, 'admin@clinic.test', 'admin', { last_login_at: '2026-06-01T09:00:00Z' }),
            user(2, 'pat@clinic.test', 'subject', { subject: { id: 7, code: 'PT-07' } }),
            user(3, 'off@clinic.test', 'therapist', { is_active: false }),
          ])
        : undefined,
    );
    renderPage();
    const pat = await screen.findByTestId('user-row-pat@clinic.test');
    expect(within(pat).getByTestId('user-subject').textContent).toBe('PT-07');
    expect(within(pat).getByTestId('user-role').textContent).toContain('Subject');
    expect(within(pat).getByText('Never')).toBeTruthy();
    const off = screen.getByTestId('user-row-off@clinic.test');
    expect(within(off).getByTestId('user-active').textContent).toBe('Deactivated');
    expect(within(off).getByTestId('user-toggle-active').textContent).toBe('Reactivate');
    // One cannot deactivate oneself from here.
    const me = screen.getByTestId('user-row-admin@clinic.test');
    expect((within(me).getByTestId('user-toggle-active') as HTMLButtonElement).disabled).toBe(true);
  });

  it('creates a subject-role user linked by code, and names the field when the code is unknown', async () => {
    let users = [user(1, 'admin@clinic.test', 'admin')];
    const seen = stubFetch((req) => {
      if (req.path === '/api/v1/users' && req.method === 'GET') return jsonResponse(200, users);
      if (req.path === '/api/v1/users' && req.method === 'POST') {
        const body = req.body as { subject_code: string; email: string };
        if (body.subject_code === 'NOPE') {
          return jsonResponse(422, { error: { status: 422, code: 'validation_error', message: 'There is no subject record with the code NOPE', fields: { subject_code: 'no subject record with the code NOPE' } } });
        }
        const created = user(5, body.email, 'subject', { subject: { id: 7, code: 'PT-07' } });
        users = [...users, created];
        return jsonResponse(201, created);
      }
      return undefined;
    });
    renderPage();
    await screen.findByTestId('users-table');
    fireEvent.change(screen.getByTestId('new-email'), { target: { value: 'pat@clinic.test' } });
    fireEvent.change(screen.getByTestId('new-role'), { target: { value: 'subject' } });
    fireEvent.change(screen.getByTestId('new-subject-code'), { target: { value: 'NOPE' } });
    fireEvent.click(screen.getByTestId('new-type-password'));
    fireEvent.change(screen.getByTestId('new-password'), { target: { value: 'short' } });
    fireEvent.click(screen.getByTestId('new-user-submit'));
    expect(screen.getByTestId('new-password-error').textContent).toBe('The password must be 10 to 256 characters long.');
    expect(seen.filter((r) => r.method === 'POST')).toHaveLength(0);

    fireEvent.change(screen.getByTestId('new-password'), { target: { value: 'a-long-enough-one' } });
    fireEvent.click(screen.getByTestId('new-user-submit'));
    expect((await screen.findByTestId('new-subject_code-error')).textContent).toBe(
      'Subject code: There is no subject record with the code NOPE',
    );

    fireEvent.change(screen.getByTestId('new-subject-code'), { target: { value: 'PT-07' } });
    fireEvent.click(screen.getByTestId('new-user-submit'));
    expect((await screen.findByTestId('users-status')).textContent).toContain('linked to PT-07');
    const post = seen.filter((r) => r.method === 'POST').at(-1);
    expect(post?.body).toEqual({ email: 'pat@clinic.test', full_name: null, role: 'subject', subject_code: 'PT-07', password: 'a-long-enough-one' });
    expect(within(await screen.findByTestId('user-row-pat@clinic.test')).getByTestId('user-subject').textContent).toBe('PT-07');
  });

  it('generates a one-time password on create: the server resets it and it is shown once', async () => {
    const seen = stubFetch((req) => {
      if (req.path === '/api/v1/users' && req.method === 'GET') return jsonResponse(200, [user(1, 'admin@clinic.test', 'admin')]);
      if (req.path === '/api/v1/users' && req.method === 'POST') return jsonResponse(201, user(6, 'new@clinic.test', 'therapist'));
      if (req.path === '/api/v1/users/6/reset-password') return jsonResponse(200, { user_id: 6, password: 'Once-Only-123' });
      return undefined;
    });
    renderPage();
    await screen.findByTestId('users-table');
    fireEvent.change(screen.getByTestId('new-email'), { target: { value: 'new@clinic.test' } });
    fireEvent.click(screen.getByTestId('new-user-submit'));
    const box = await screen.findByTestId('one-time-password');
    expect(within(box).getByTestId('one-time-value').textContent).toBe('Once-Only-123');
    expect(box.textContent).toContain('will not be shown again');
    expect(seen.map((r) => `${r.method} ${r.path}`)).toContain('POST /api/v1/users/6/reset-password');
    fireEvent.click(within(box).getByTestId('one-time-done'));
    expect(screen.queryByTestId('one-time-password')).toBeNull();
    expect(screen.queryByText('Once-Only-123')).toBeNull();
  });

  it('resets a password after a confirm step and offers to copy the one-time password', async () => {
    const writeText = vi.fn(async () => {});
    Object.defineProperty(navigator, 'clipboard', { value: { writeText }, configurable: true });
    stubFetch((req) => {
      if (req.path === '/api/v1/users') return jsonResponse(200, [user(1, 'admin@clinic.test', 'admin'), user(2, 't@clinic.test', 'therapist')]);
      if (req.path === '/api/v1/users/2/reset-password') return jsonResponse(200, { user_id: 2, password: 'Fresh-Secret-9' });
      return undefined;
    });
    renderPage();
    const row = await screen.findByTestId('user-row-t@clinic.test');
    fireEvent.click(within(row).getByTestId('user-reset'));
    fireEvent.click(screen.getByTestId('confirm-reset-ok'));
    const box = await screen.findByTestId('one-time-password');
    fireEvent.click(within(box).getByTestId('one-time-copy'));
    await waitFor(() => expect(writeText).toHaveBeenCalledWith('Fresh-Secret-9'));
    expect((await within(box).findByTestId('one-time-copy')).textContent).toBe('Copied');
  });

  it('deactivates after a confirm step, and says why a refused change was refused', async () => {
    let active = true;
    const seen = stubFetch((req) => {
      if (req.path === '/api/v1/users' && req.method === 'GET') return jsonResponse(200, [user(1, 'admin@clinic.test', 'admin'), user(2, 't@clinic.test', 'therapist', { is_active: active })]);
      if (req.path === '/api/v1/users/2' && req.method === 'PATCH') {
        const body = req.body as Record<string, unknown>;
        if ('subject_code' in body) return jsonResponse(422, { error: { status: 422, code: 'validation_error', message: 'Only a user with the subject role can be linked to a subject record', fields: { subject_code: 'only for the subject role' } } });
        active = body.is_active as boolean;
        return jsonResponse(200, user(2, 't@clinic.test', 'therapist', { is_active: active }));
      }
      return undefined;
    });
    renderPage();
    const row = await screen.findByTestId('user-row-t@clinic.test');
    fireEvent.click(within(row).getByTestId('user-toggle-active'));
    // Cancel changes nothing.
    fireEvent.click(screen.getByTestId('dialog-cancel'));
    expect(seen.filter((r) => r.method === 'PATCH')).toHaveLength(0);
    fireEvent.click(within(row).getByTestId('user-toggle-active'));
    fireEvent.click(screen.getByTestId('confirm-active-ok'));
    expect((await screen.findByTestId('users-status')).textContent).toContain('deactivated');
    expect(seen.find((r) => r.method === 'PATCH')?.body).toEqual({ is_active: false });
    await waitFor(() => expect(within(screen.getByTestId('user-row-t@clinic.test')).getByTestId('user-active').textContent).toBe('Deactivated'));

    // Role to subject and a code: the server's refusal is shown naming the field.
    fireEvent.click(within(screen.getByTestId('user-row-t@clinic.test')).getByTestId('user-edit'));
    fireEvent.change(screen.getByTestId('edit-role'), { target: { value: 'subject' } });
    fireEvent.change(screen.getByTestId('edit-subject-code'), { target: { value: 'PT-01' } });
    fireEvent.click(screen.getByTestId('edit-save'));
    expect((await screen.findByTestId('user-row-error')).textContent).toBe(
      'Subject code: Only a user with the subject role can be linked to a subject record',
    );
    expect(seen.filter((r) => r.method === 'PATCH').at(-1)?.body).toEqual({ role: 'subject', subject_code: 'PT-01' });
  });
});

describe('userErrorText', () => {
  it("shows the strength policy's own sentence, and the length rule otherwise", () => {
    const weak = 'Password is too easy to guess: Repeats like "aaa" are easy to guess.';
    const base = { status: 422, code: 'validation_error', message: 'Invalid request' };
    expect(userErrorText({ ...base, fields: { password: weak } })).toBe(weak);
    expect(userErrorText({ ...base, fields: { password: 'String should have at least 10 characters' } })).toBe(
      'Password: must be 10 to 256 characters long.',
    );
  });
});
