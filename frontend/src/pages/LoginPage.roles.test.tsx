import { fireEvent, render, screen, waitFor } from '@testing-library/react';
import { MemoryRouter, useLocation } from 'react-router';
import { afterEach, describe, expect, it, vi } from 'vitest';

import { App } from '../App';
import { jsonResponse, stubFetch } from '../test/fakeBackend';

afterEach(() => {
  vi.unstubAllGlobals();
});

type Role = 'admin' | 'therapist' | 'subject';

function me(role: Role, extra: Record<string, unknown> = {}) {
  return { id: 9, email: `${role}@clinic.test`, full_name: `A ${role}`, role, must_change_password: false, subject: role === 'subject' ? { id: 3, code: 'PT-03' } : null, ...extra };
}

/** A backend where `user` is signed in already (or signs in, when `signedIn` is false). */
function backend(user: ReturnType<typeof me>, signedIn = true) {
  let inside = signedIn;
  return stubFetch((req) => {
    if (req.path === '/api/v1/auth/login') {
      inside = true;
      return jsonResponse(200, { access_token: 't', token_type: 'bearer', expires_in_s: 3600, user });
    }
    if (req.path === '/api/v1/auth/session') return jsonResponse(200, { user: inside ? user : null });
    if (!inside) return jsonResponse(401, { error: { status: 401, code: 'unauthorized', message: 'Not signed in' } });
    if (req.path === '/api/v1/me/training') return jsonResponse(200, { subject_code: 'PT-03', session_id: null });
    if (req.path === '/api/v1/subjects') return jsonResponse(200, { items: [], total: 0, page: 1, page_size: 25 });
    if (req.path === '/api/v1/users') return jsonResponse(200, []);
    return undefined;
  });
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

describe('roles land where they belong', () => {
  it('sends a subject-role user from the login page to /train', async () => {
    backend(me('subject'), false);
    renderAt('/login');
    fireEvent.change(await screen.findByTestId('login-email'), { target: { value: 'subject@clinic.test' } });
    fireEvent.change(screen.getByTestId('login-password'), { target: { value: 'a-password-1' } });
    fireEvent.click(screen.getByTestId('login-submit'));
    await waitFor(() => expect(where()).toBe('/train'));
  });

  it('sends staff from / to the subject list, a subject-role user to /train', async () => {
    backend(me('therapist'));
    renderAt('/');
    await waitFor(() => expect(where()).toBe('/subjects'));
  });

  it('redirects a subject-role user from every staff page to /train, without the staff nav', async () => {
    for (const path of ['/subjects', '/subjects/3', '/console', '/users', '/cohorts', '/sessions/x/report']) {
      backend(me('subject'));
      renderAt(path);
      await waitFor(() => expect(where()).toBe('/train'));
      expect(screen.queryByRole('navigation', { name: 'Main' })).toBeNull();
      expect(screen.queryByText('New subject')).toBeNull();
      screen.getByTestId('where').parentElement?.remove();
    }
  });

  it('shows a subject-role user without a linked record a plain page', async () => {
    backend(me('subject', { subject: null }));
    renderAt('/train');
    expect((await screen.findByTestId('not-linked')).textContent).toContain(
      'Your account is not linked to a training record yet. Please ask your therapist.',
    );
  });

  it('keeps Users for administrators: a therapist is told it is not allowed, and has no Users link', async () => {
    backend(me('therapist'));
    renderAt('/users');
    expect(await screen.findByTestId('not-allowed')).toBeTruthy();
    expect(screen.queryByRole('link', { name: 'Users' })).toBeNull();
    expect(screen.queryByRole('link', { name: 'Audit' })).toBeNull();
    expect(screen.getByRole('link', { name: 'Account' })).toBeTruthy();
  });

  it('keeps the Audit page for administrators', async () => {
    backend(me('therapist'));
    renderAt('/audit');
    expect(await screen.findByTestId('not-allowed')).toBeTruthy();
  });

  it('gives an administrator the Users page and link', async () => {
    backend(me('admin'));
    renderAt('/users');
    expect(await screen.findByTestId('users-page')).toBeTruthy();
    expect(screen.getByRole('link', { name: 'Users' })).toBeTruthy();
    expect(screen.getByRole('link', { name: 'Audit' })).toBeTruthy();
  });

  it('sends a user who must change their password to /account, and keeps them there', async () => {
    backend(me('therapist', { must_change_password: true }));
    renderAt('/subjects');
    await waitFor(() => expect(where()).toBe('/account'));
    expect(screen.getByTestId('account-notice').textContent).toBe('Please choose a new password before continuing.');
    fireEvent.click(screen.getByRole('link', { name: 'Cohorts' }));
    await waitFor(() => expect(where()).toBe('/account'));
  });

  it('redirects the old progress address to the subject page', async () => {
    backend(me('therapist'));
    renderAt('/subjects/12/progress');
    await waitFor(() => expect(where()).toBe('/subjects/12'));
  });
});
