import { fireEvent, render, screen } from '@testing-library/react';
import { MemoryRouter } from 'react-router';
import { afterEach, describe, expect, it, vi } from 'vitest';

import { AuthContext } from '../auth';
import { jsonResponse, stubFetch } from '../test/fakeBackend';
import { AccountPage } from './AccountPage';

afterEach(() => {
  vi.unstubAllGlobals();
});

function renderPage(refresh = vi.fn(async () => {})) {
  const user = { id: 4, email: 'pat@clinic.test', full_name: 'Pat Doe', role: 'subject' as const, subject: { id: 7, code: 'PT-07' } };
  const auth = { state: { status: 'signed-in' as const, user }, signedIn: () => {}, signOut: async () => {}, refresh };
  render(
    <AuthContext.Provider value={auth}>
      <MemoryRouter>
        <AccountPage />
      </MemoryRouter>
    </AuthContext.Provider>,
  );
  return refresh;
}

function fill(current: string, next: string, confirm: string) {
  fireEvent.change(screen.getByTestId('current-password'), { target: { value: current } });
  fireEvent.change(screen.getByTestId('new-password'), { target: { value: next } });
  fireEvent.change(screen.getByTestId('confirm-password'), { target: { value: confirm } });
  fireEvent.click(screen.getByTestId('change-password'));
}

describe('AccountPage', () => {
  it('checks length and the repeat before asking the server', () => {
    const seen = stubFetch(() => undefined);
    renderPage();
    fill('old-password-1', 'short', 'short');
    expect(screen.getByText('The new password must be at least 10 characters long.')).toBeTruthy();
    fill('old-password-1', 'a-new-long-one', 'a-new-long-two');
    expect(screen.getByText('The two new passwords do not match.')).toBeTruthy();
    expect(seen).toHaveLength(0);
  });

  it('words a wrong current password for a person', async () => {
    stubFetch((req) =>
      req.path === '/api/v1/auth/change-password'
        ? jsonResponse(422, { error: { status: 422, code: 'validation_error', message: 'The current password is not correct', fields: { current_password: 'does not match' } } })
        : undefined,
    );
    renderPage();
    fill('wrong-one', 'a-new-long-one', 'a-new-long-one');
    expect(await screen.findByText('The current password is not correct.')).toBeTruthy();
    expect(screen.queryByText('does not match')).toBeNull();
  });

  it('changes the password, says so, and re-reads the session', async () => {
    const seen = stubFetch((req) => (req.path === '/api/v1/auth/change-password' ? jsonResponse(204, null) : undefined));
    const refresh = renderPage();
    fill('old-password-1', 'a-new-long-one', 'a-new-long-one');
    expect((await screen.findByTestId('password-changed')).textContent).toContain('Your password has been changed.');
    expect(seen[0]?.body).toEqual({ current_password: 'old-password-1', new_password: 'a-new-long-one' });
    expect(refresh).toHaveBeenCalled();
    expect((screen.getByTestId('current-password') as HTMLInputElement).value).toBe('');
  });
});
