/**
 * When a login ends (idle timeout, lifetime, signed out everywhere), the user lands on
 * the login page with a plain sentence saying why (issue 14 item 6).
 */
import { fireEvent, render, screen, waitFor } from '@testing-library/react';
import { MemoryRouter, useLocation } from 'react-router';
import { afterEach, describe, expect, it, vi } from 'vitest';

import { App } from './App';
import { SIGNED_OUT_EVERYWHERE_NOTICE } from './auth';
import { jsonResponse, stubFetch } from './test/fakeBackend';

afterEach(() => {
  vi.unstubAllGlobals();
});

const IDLE_SENTENCE = 'You were signed out after 30 minutes without activity. Please sign in again.';

function me(role: 'admin' | 'therapist') {
  return { id: 9, email: `${role}@clinic.test`, full_name: `A ${role}`, role, must_change_password: false, subject: null };
}

function Where() {
  return <output data-testid="where">{useLocation().pathname}</output>;
}

function renderAt(path: string) {
  render(
    <MemoryRouter initialEntries={[path]}>
      <App />
      <Where />
    </MemoryRouter>,
  );
}

const where = () => screen.getByTestId('where').textContent;
const idle = () => jsonResponse(401, { error: { status: 401, code: 'session_idle', message: IDLE_SENTENCE, fields: {} } });

describe('a login that ends', () => {
  it('sends the user to the login page saying they were signed out for inactivity', async () => {
    let alive = true;
    stubFetch((req) => {
      if (req.path === '/api/v1/auth/session') return jsonResponse(200, { user: alive ? me('therapist') : null });
      if (req.path === '/api/v1/subjects') {
        alive = false; // the server found the login idle
        return idle();
      }
      return undefined;
    });
    renderAt('/subjects');
    await waitFor(() => expect(where()).toBe('/login'));
    expect((await screen.findByTestId('login-notice')).textContent).toBe(IDLE_SENTENCE);
    expect(screen.queryByTestId('login-error')).toBeNull();
  });

  it('says so after a reload too (the session probe tells how the login ended)', async () => {
    stubFetch((req) =>
      req.path === '/api/v1/auth/session'
        ? jsonResponse(200, { user: null, ended: 'session_idle', ended_message: IDLE_SENTENCE })
        : undefined,
    );
    renderAt('/subjects');
    await waitFor(() => expect(where()).toBe('/login'));
    expect((await screen.findByTestId('login-notice')).textContent).toBe(IDLE_SENTENCE);
  });

  it('shows no notice to someone who simply is not signed in', async () => {
    stubFetch((req) => (req.path === '/api/v1/auth/session' ? jsonResponse(200, { user: null }) : undefined));
    renderAt('/subjects');
    await waitFor(() => expect(where()).toBe('/login'));
    await screen.findByTestId('login-email');
    expect(screen.queryByTestId('login-notice')).toBeNull();
  });
});

describe('sign out everywhere', () => {
  it('from the Account page: ends every login and lands on the login page saying so', async () => {
    let alive = true;
    const seen = stubFetch((req) => {
      if (req.path === '/api/v1/auth/session') return jsonResponse(200, { user: alive ? me('therapist') : null });
      if (req.path === '/api/v1/auth/logout-all') {
        alive = false;
        return jsonResponse(200, { sessions_ended: 3 });
      }
      return undefined;
    });
    renderAt('/account');
    fireEvent.click(await screen.findByTestId('sign-out-everywhere'));
    // A confirm step first: nothing is sent yet.
    expect(seen.some((r) => r.path === '/api/v1/auth/logout-all')).toBe(false);
    fireEvent.click(screen.getByTestId('confirm-everywhere-ok'));
    await waitFor(() => expect(where()).toBe('/login'));
    expect((await screen.findByTestId('login-notice')).textContent).toBe(SIGNED_OUT_EVERYWHERE_NOTICE);
    expect(seen.filter((r) => r.path === '/api/v1/auth/logout-all').map((r) => r.method)).toEqual(['POST']);
    // The server already ended this login: no separate logout call.
    expect(seen.some((r) => r.path === '/api/v1/auth/logout')).toBe(false);
  });

  it('from the Account page: a failure is said and the user stays', async () => {
    stubFetch((req) => {
      if (req.path === '/api/v1/auth/session') return jsonResponse(200, { user: me('therapist') });
      if (req.path === '/api/v1/auth/logout-all') return jsonResponse(503, { error: { status: 503, code: 'unavailable', message: 'busy', fields: {} } });
      return undefined;
    });
    renderAt('/account');
    fireEvent.click(await screen.findByTestId('sign-out-everywhere'));
    fireEvent.click(screen.getByTestId('confirm-everywhere-ok'));
    expect((await screen.findByTestId('everywhere-error')).textContent).toBe('Could not sign out everywhere. Please try again.');
    expect(where()).toBe('/account');
  });

  it('for another user, by an admin on the Users page', async () => {
    const other = { ...me('therapist'), id: 12, is_active: true, created_at: '2026-01-01T00:00:00Z', last_login_at: null };
    const self = { ...me('admin'), is_active: true, created_at: '2026-01-01T00:00:00Z', last_login_at: null };
    const seen = stubFetch((req) => {
      if (req.path === '/api/v1/auth/session') return jsonResponse(200, { user: me('admin') });
      if (req.path === '/api/v1/users') return jsonResponse(200, [self, other]);
      if (req.path === '/api/v1/users/12/sign-out') return jsonResponse(200, { sessions_ended: 2 });
      return undefined;
    });
    renderAt('/users');
    const row = await screen.findByTestId('user-row-therapist@clinic.test');
    const own = await screen.findByTestId('user-row-admin@clinic.test');
    // Your own: the Account page's "Sign out everywhere" instead.
    expect((own.querySelector('[data-testid="user-sign-out"]') as HTMLButtonElement).disabled).toBe(true);
    fireEvent.click(row.querySelector('[data-testid="user-sign-out"]') as HTMLElement);
    fireEvent.click(screen.getByTestId('confirm-sign-out-ok'));
    expect((await screen.findByTestId('users-status')).textContent).toBe(
      'therapist@clinic.test is signed out everywhere (2 sign-ins ended).',
    );
    expect(seen.filter((r) => r.path === '/api/v1/users/12/sign-out').map((r) => r.method)).toEqual(['POST']);
  });
});
