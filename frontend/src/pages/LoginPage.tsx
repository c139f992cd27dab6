import { useState, type FormEvent } from 'react';
import { Navigate, useLocation, useNavigate } from 'react-router';

import { call, login } from '../api/client';
import { landingFor, useAuth } from '../auth';

/** Shown for every failed sign-in, whatever the reason: it must not tell which part was wrong. */
export const GENERIC_LOGIN_ERROR = 'The email or password is incorrect.';

function retryAfterText(response: Response | undefined): string {
  const seconds = Number(response?.headers.get('Retry-After'));
  if (Number.isFinite(seconds) && seconds > 0) {
    return seconds < 90 ? ` Try again in ${Math.ceil(seconds)} seconds.` : ` Try again in ${Math.ceil(seconds / 60)} minutes.`;
  }
  return ' Please wait a minute and try again.';
}

export function LoginPage() {
  const { state, signedIn } = useAuth();
  const navigate = useNavigate();
  const location = useLocation();
  // Back to the page that sent here, else the user's own landing (by role); "/"
  // counts as none, so a subject-role user lands on /train, staff on /subjects.
  const fromState = (location.state as { from?: string } | null)?.from;
  // Why the user is here, when a login ended (idle, expired, signed out everywhere).
  const notice =
    (location.state as { notice?: string } | null)?.notice ?? (state.status === 'signed-out' ? state.notice : undefined) ?? null;
  const from = fromState && fromState !== '/' ? fromState : null;

  const [email, setEmail] = useState('');
  const [password, setPassword] = useState('');
  const [error, setError] = useState<string | null>(null);
  const [busy, setBusy] = useState(false);

  if (state.status === 'signed-in') return <Navigate to={from ?? landingFor(state.user)} replace />;

  async function onSubmit(event: FormEvent<HTMLFormElement>) {
    event.preventDefault();
    setBusy(true);
    setError(null);
    const result = await call(login({ body: { email: email.trim(), password } }));
    setBusy(false);
    if (result.ok) {
      signedIn(result.data.user);
      navigate(from ?? landingFor(result.data.user), { replace: true });
      return;
    }
    const { status } = result.error;
    if (status === 429) {
      setError(`Too many sign-in attempts.${retryAfterText(result.response)}`);
    } else if (status === 401 || status === 422) {
      setError(GENERIC_LOGIN_ERROR);
    } else {
      setError(result.error.message);
    }
  }

  return (
    <main className="login-page">
      <div className="login-card">
        <h1 className="brand brand--large">Duet</h1>
        <p className="muted">Bimanual upper-limb rehabilitation</p>
        <form onSubmit={onSubmit} noValidate aria-labelledby="login-heading">
          <h2 id="login-heading">Sign in</h2>
          {notice && !error ? (
            <p className="alert" role="status" data-testid="login-notice">
              {notice}
            </p>
          ) : null}
          {error && (
            <p className="alert alert--error" role="alert" data-testid="login-error">
              {error}
            </p>
          )}
          <div className="field">
            <label htmlFor="login-email">Email</label>
            <input
              id="login-email"
              data-testid="login-email"
              type="email"
              name="email"
              autoComplete="username"
              // eslint-disable-next-line jsx-a11y/no-autofocus -- the page's one task is signing in: focus starts on its first field, before any other content
              autoFocus
              required
              value={email}
              onChange={(e) => setEmail(e.target.value)}
            />
          </div>
          <div className="field">
            <label htmlFor="login-password">Password</label>
            <input
              id="login-password"
              data-testid="login-password"
              type="password"
              name="password"
              autoComplete="current-password"
              required
              value={password}
              onChange={(e) => setPassword(e.target.value)}
            />
          </div>
          <button type="submit" className="button button--primary button--wide" data-testid="login-submit" disabled={busy}>
            {busy ? 'Signing in…' : 'Sign in'}
          </button>
        </form>
      </div>
    </main>
  );
}
