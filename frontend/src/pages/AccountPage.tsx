import { useState, type FormEvent } from 'react';
import { Link, useLocation } from 'react-router';

import { call, logoutAll, type ApiError } from '../api/client';
import { changePassword } from '../api/generated/sdk.gen';
import { landingFor, SIGNED_OUT_EVERYWHERE_NOTICE, useAuth, useUser } from '../auth';
import { ConfirmDialog } from '../components/ConfirmDialog';
import './account.css';

/** The server's password rule (backend/schemas/users.py): 10 to 256 characters. */
export const MIN_PASSWORD = 10;
/** The server's password-strength refusals, shown as they are (they are written for a person). */
export const STRENGTH_REFUSAL = /too easy to guess|email address/i;
export const MAX_PASSWORD = 256;

type Field = 'current_password' | 'new_password' | 'confirm';
type Errors = Partial<Record<Field, string>>;

/** A new password's problem in words a person reads, or null when it is fine. */
export function newPasswordProblem(password: string): string | null {
  if (password.length < MIN_PASSWORD) return `The new password must be at least ${MIN_PASSWORD} characters long.`;
  if (password.length > MAX_PASSWORD) return `The new password must be at most ${MAX_PASSWORD} characters long.`;
  return null;
}

/** The server's answer, per field, in plain words (never its raw text for known cases). */
function serverErrors(error: ApiError): { fields: Errors; form: string | null } {
  const fields: Errors = {};
  if (error.fields.current_password !== undefined) fields.current_password = 'The current password is not correct.';
  const np = error.fields.new_password;
  if (np !== undefined) {
    fields.new_password = /same|differ/i.test(np) || /differ/i.test(error.message)
      ? 'The new password must be different from the current one.'
      : STRENGTH_REFUSAL.test(np)
        ? np.replace(/^Password\b/, 'The new password')
        : `The new password must be ${MIN_PASSWORD} to ${MAX_PASSWORD} characters long.`;
  }
  if (Object.keys(fields).length > 0) return { fields, form: null };
  if (error.status === 0) return { fields, form: 'Cannot reach the server. Check the connection and try again.' };
  return { fields, form: 'The password could not be changed. Please try again.' };
}

/** /account: change your own password, sign out everywhere (every role). */
export function AccountPage() {
  const user = useUser();
  const { refresh, signOut } = useAuth();
  const [askEverywhere, setAskEverywhere] = useState(false);
  const [everywhereError, setEverywhereError] = useState<string | null>(null);
  const location = useLocation();
  const notice = (location.state as { notice?: string } | null)?.notice ?? (user.must_change_password ? 'Please choose a new password before continuing.' : null);
  const [current, setCurrent] = useState('');
  const [next, setNext] = useState('');
  const [confirm, setConfirm] = useState('');
  const [errors, setErrors] = useState<Errors>({});
  const [formError, setFormError] = useState<string | null>(null);
  const [done, setDone] = useState(false);
  const [busy, setBusy] = useState(false);

  async function onSubmit(event: FormEvent<HTMLFormElement>) {
    event.preventDefault();
    setDone(false);
    setFormError(null);
    const local: Errors = {};
    if (!current) local.current_password = 'Enter your current password.';
    const problem = newPasswordProblem(next);
    if (problem) local.new_password = problem;
    else if (next === current) local.new_password = 'The new password must be different from the current one.';
    if (!local.new_password && confirm !== next) local.confirm = 'The two new passwords do not match.';
    setErrors(local);
    if (Object.keys(local).length > 0) return;
    setBusy(true);
    const result = await call(changePassword({ body: { current_password: current, new_password: next } }));
    setBusy(false);
    if (result.ok) {
      setCurrent('');
      setNext('');
      setConfirm('');
      setDone(true);
      await refresh(); // clears must_change_password: the other pages open again
      return;
    }
    const { fields, form } = serverErrors(result.error);
    setErrors(fields);
    setFormError(form);
  }

  async function signOutEverywhere() {
    setAskEverywhere(false);
    setEverywhereError(null);
    const result = await call(logoutAll());
    if (result.ok) {
      // The server has ended this login too: only the local state is left to clear.
      await signOut({ notice: SIGNED_OUT_EVERYWHERE_NOTICE, server: false });
      return;
    }
    setEverywhereError(
      result.error.status === 0
        ? 'Cannot reach the server. Check the connection and try again.'
        : 'Could not sign out everywhere. Please try again.',
    );
  }

  const describe = (field: Field) => (errors[field] ? `${field}-error` : undefined);

  return (
    <section className="account-page" data-testid="account-page">
      <h1>Your account</h1>
      <p className="muted">
        Signed in as <strong>{user.full_name || user.email}</strong> ({user.email})
      </p>
      {notice && !done ? (
        <p className="alert" role="status" data-testid="account-notice">
          {notice}
        </p>
      ) : null}
      {done ? (
        <div className="alert alert--success" role="status" data-testid="password-changed">
          <p>Your password has been changed. Your other sign-ins have ended; this one stays signed in.</p>
          <p>
            <Link to={landingFor(user)}>Continue</Link>
          </p>
        </div>
      ) : null}
      {formError ? (
        <p className="alert alert--error" role="alert" data-testid="account-error">
          {formError}
        </p>
      ) : null}
      <form className="account-form" onSubmit={onSubmit} noValidate aria-labelledby="password-heading">
        <h2 id="password-heading">Change your password</h2>
        <div className="field">
          <label htmlFor="current-password">Current password</label>
          <input id="current-password" data-testid="current-password" type="password" autoComplete="current-password"
            value={current} onChange={(e) => setCurrent(e.target.value)} aria-invalid={!!errors.current_password} aria-describedby={describe('current_password')} />
          {errors.current_password ? <p className="field__error" id="current_password-error">{errors.current_password}</p> : null}
        </div>
        <div className="field">
          <label htmlFor="new-password">New password</label>
          <input id="new-password" data-testid="new-password" type="password" autoComplete="new-password"
            value={next} onChange={(e) => setNext(e.target.value)} aria-invalid={!!errors.new_password} aria-describedby={`new-password-hint ${describe('new_password') ?? ''}`.trim()} />
          <p className="field__hint" id="new-password-hint">
            At least {MIN_PASSWORD} characters. A few unrelated words make a strong one.
          </p>
          {errors.new_password ? <p className="field__error" id="new_password-error">{errors.new_password}</p> : null}
        </div>
        <div className="field">
          <label htmlFor="confirm-password">New password again</label>
          <input id="confirm-password" data-testid="confirm-password" type="password" autoComplete="new-password"
            value={confirm} onChange={(e) => setConfirm(e.target.value)} aria-invalid={!!errors.confirm} aria-describedby={describe('confirm')} />
          {errors.confirm ? <p className="field__error" id="confirm-error">{errors.confirm}</p> : null}
        </div>
        <button type="submit" className="button button--primary" data-testid="change-password" disabled={busy}>
          {busy ? 'Changing…' : 'Change password'}
        </button>
      </form>
      <section className="account-everywhere" aria-labelledby="everywhere-heading">
        <h2 id="everywhere-heading">Sign out everywhere</h2>
        <p className="muted">
          Ends every sign-in of yours, on other computers and tablets and on this one. Use it if you forgot to sign out
          somewhere, or think someone else knows your password.
        </p>
        {everywhereError ? (
          <p className="alert alert--error" role="alert" data-testid="everywhere-error">
            {everywhereError}
          </p>
        ) : null}
        <button type="button" className="button" data-testid="sign-out-everywhere" onClick={() => setAskEverywhere(true)}>
          Sign out everywhere
        </button>
      </section>
      {askEverywhere ? (
        <ConfirmDialog
          title="Sign out everywhere?"
          confirmLabel="Sign out everywhere"
          onConfirm={() => void signOutEverywhere()}
          onCancel={() => setAskEverywhere(false)}
          testId="confirm-everywhere"
          confirmTestId="confirm-everywhere-ok"
        >
          <p>You are signed out on every device, this one included. You can sign in again with your password.</p>
        </ConfirmDialog>
      ) : null}
    </section>
  );
}
