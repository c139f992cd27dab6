import { fireEvent, render, screen } from '@testing-library/react';
import { MemoryRouter } from 'react-router';
import { describe, expect, it, vi } from 'vitest';

import { App } from '../App';
import { GENERIC_LOGIN_ERROR } from './LoginPage';

function jsonResponse(status: number, body: unknown, headers: Record<string, string> = {}): Response {
  return new Response(JSON.stringify(body), { status, headers: { 'Content-Type': 'application/json', ...headers } });
}

const unauthorized = () => jsonResponse(401, { error: { status: 401, code: 'unauthorized', message: 'Not signed in' } });

/** A fake backend: no session; the login answers with `loginResponse`. */
function stubBackend(loginResponse: () => Response) {
  const fetchMock = vi.fn(async (request: Request) => {
    const path = new URL(request.url).pathname;
    if (path === '/api/v1/auth/login') return loginResponse();
    return unauthorized();
  });
  vi.stubGlobal('fetch', fetchMock);
  return fetchMock;
}

async function submitLogin() {
  fireEvent.change(await screen.findByTestId('login-email'), { target: { value: 'therapist@example.org' } });
  fireEvent.change(screen.getByTestId('login-password'), { target: { value: 'wrong password' } });
  fireEvent.click(screen.getByTestId('login-submit'));
}

describe('sign-in', () => {
  it('sends a signed-out visitor of /subjects to the login page', async () => {
    stubBackend(unauthorized);
    render(
      <MemoryRouter initialEntries={['/subjects']}>
        <App />
      </MemoryRouter>,
    );
    expect(await screen.findByTestId('login-submit')).toBeTruthy();
    expect(screen.queryByTestId('subject-list')).toBeNull();
  });

  it('shows one generic message for wrong credentials', async () => {
    stubBackend(() => jsonResponse(401, { error: { status: 401, code: 'unauthorized', message: 'Unknown email foo' } }));
    render(
      <MemoryRouter initialEntries={['/login']}>
        <App />
      </MemoryRouter>,
    );
    await submitLogin();
    expect((await screen.findByTestId('login-error')).textContent).toBe(GENERIC_LOGIN_ERROR);
  });

  it('says clearly when sign-in is rate limited', async () => {
    stubBackend(() =>
      jsonResponse(429, { error: { status: 429, code: 'rate_limited', message: 'Too many attempts' } }, { 'Retry-After': '30' }),
    );
    render(
      <MemoryRouter initialEntries={['/login']}>
        <App />
      </MemoryRouter>,
    );
    await submitLogin();
    expect((await screen.findByTestId('login-error')).textContent).toBe('Too many sign-in attempts. Try again in 30 seconds.');
  });

  it('lands on the subject list after signing in', async () => {
    const me = { id: 1, email: 'therapist@example.org', full_name: 'Dr Rivera', role: 'therapist' };
    let signedIn = false;
    vi.stubGlobal(
      'fetch',
      vi.fn(async (request: Request) => {
        const path = new URL(request.url).pathname;
        if (path === '/api/v1/auth/login') {
          signedIn = true;
          return jsonResponse(200, { access_token: 't', token_type: 'bearer', expires_in_s: 3600, user: me });
        }
        if (!signedIn) return unauthorized();
        if (path === '/api/v1/me') return jsonResponse(200, me);
        if (path === '/api/v1/subjects') return jsonResponse(200, { items: [], total: 0, page: 1, page_size: 25 });
        return jsonResponse(404, { error: { status: 404, code: 'not_found', message: 'Not found' } });
      }),
    );
    render(
      <MemoryRouter initialEntries={['/subjects']}>
        <App />
      </MemoryRouter>,
    );
    await submitLogin();
    expect(await screen.findByTestId('subject-list')).toBeTruthy();
    expect(screen.getByTestId('current-user').textContent).toContain('Dr Rivera');
    expect(screen.getByTestId('logout')).toBeTruthy();
  });
});
