import { useCallback, useEffect, useState, type FormEvent } from 'react';

import { call, type ApiError } from '../api/client';
import {
  createUser,
  listUsers,
  resetPassword,
  signOutUser,
  updateUser,
} from '../api/generated/sdk.gen';
import type { UserOut, UserUpdate } from '../api/generated/types.gen';
import { useUser } from '../auth';
import { ConfirmDialog } from '../components/ConfirmDialog';
import { OneTimeSecret } from '../components/OneTimeSecret';
import { MAX_PASSWORD, MIN_PASSWORD, STRENGTH_REFUSAL } from './AccountPage';
import './users.css';

type Role = UserOut['role'];
const ROLE_LABELS: Record<Role, string> = { admin: 'Administrator', therapist: 'Therapist', subject: 'Subject (patient)' };
const FIELD_LABELS: Record<string, string> = {
  email: 'Email',
  full_name: 'Name',
  role: 'Role',
  subject_code: 'Subject code',
  password: 'Password',
  is_active: 'Active',
};

/** When, in the clinic's local time; "Never" for a user who never signed in. */
export function lastLoginText(at: string | null | undefined): string {
  if (!at) return 'Never';
  const date = new Date(at);
  return Number.isNaN(date.getTime()) ? at : date.toLocaleString(undefined, { dateStyle: 'short', timeStyle: 'short' });
}

/**
 * A server error in words a person reads, naming the field: the backend's user
 * messages are written for people ("There is no subject record with the code X");
 * a field without its own message gets ours.
 */
export function userErrorText(error: ApiError): string {
  const names = Object.keys(error.fields);
  if (error.status === 0) return 'Cannot reach the server. Check the connection and try again.';
  if (names.length === 0) return error.message;
  const [name] = names as [string];
  const label = FIELD_LABELS[name] ?? name;
  if (name === 'email' && error.status === 409) return 'Email: a user with this email already exists.';
  if (name === 'email') return 'Email: please enter a valid email address, like name@clinic.org.';
  if (name === 'password') {
    // The strength policy's sentence names the field and says why ("too easy to guess: …").
    const text = error.fields.password ?? '';
    return STRENGTH_REFUSAL.test(text) ? text : `Password: must be ${MIN_PASSWORD} to ${MAX_PASSWORD} characters long.`;
  }
  if (name === 'full_name') return 'Name: at most 200 characters.';
  if (name === 'subject_code' && error.status === 422 && /^Input|^String|should/i.test(error.message)) {
    return 'Subject code: enter the code of an existing subject record (at most 32 characters).';
  }
  return `${label}: ${error.message}`;
}

/** A password nobody typed, for "generate a one-time password": never shown, replaced at once by a server reset. */
function throwawayPassword(): string {
  const bytes = new Uint8Array(24);
  crypto.getRandomValues(bytes);
  return Array.from(bytes, (b) => b.toString(16).padStart(2, '0')).join('');
}

interface OneTime {
  email: string;
  password: string;
}

type Pending =
  | { kind: 'active'; user: UserOut }
  | { kind: 'reset'; user: UserOut }
  | { kind: 'sign-out'; user: UserOut }
  | null;

/** /users (administrators): list, create, deactivate / reactivate, sign out everywhere, reset password, role and subject link. */
export function UsersPage() {
  const me = useUser();
  const [users, setUsers] = useState<UserOut[] | null>(null);
  const [loadError, setLoadError] = useState<string | null>(null);
  const [status, setStatus] = useState<string | null>(null);
  const [rowError, setRowError] = useState<{ id: number; text: string } | null>(null);
  const [pending, setPending] = useState<Pending>(null);
  const [oneTime, setOneTime] = useState<OneTime | null>(null);
  const [editing, setEditing] = useState<number | null>(null);

  const reload = useCallback(async () => {
    const result = await call(listUsers());
    if (result.ok) {
      setUsers(result.data);
      setLoadError(null);
    } else setLoadError(userErrorText(result.error));
  }, []);

  useEffect(() => {
    void reload();
  }, [reload]);

  async function patch(user: UserOut, body: UserUpdate, done: string): Promise<boolean> {
    setRowError(null);
    setStatus(null);
    const result = await call(updateUser({ path: { user_id: user.id }, body }));
    if (!result.ok) {
      setRowError({ id: user.id, text: userErrorText(result.error) });
      return false;
    }
    setStatus(done);
    await reload();
    return true;
  }

  async function confirmPending() {
    const action = pending;
    setPending(null);
    if (action === null) return;
    const { user } = action;
    if (action.kind === 'active') {
      const on = !user.is_active;
      await patch(user, { is_active: on }, on ? `${user.email} can sign in again.` : `${user.email} is deactivated; their sign-ins have ended.`);
      return;
    }
    setRowError(null);
    if (action.kind === 'sign-out') {
      setStatus(null);
      const ended = await call(signOutUser({ path: { user_id: user.id } }));
      if (!ended.ok) {
        setRowError({ id: user.id, text: userErrorText(ended.error) });
        return;
      }
      const n = ended.data.sessions_ended;
      setStatus(
        n === 0
          ? `${user.email} was not signed in anywhere.`
          : `${user.email} is signed out everywhere (${n} sign-in${n === 1 ? '' : 's'} ended).`,
      );
      return;
    }
    const result = await call(resetPassword({ path: { user_id: user.id } }));
    if (!result.ok) {
      setRowError({ id: user.id, text: userErrorText(result.error) });
      return;
    }
    setOneTime({ email: user.email, password: result.data.password });
    await reload();
  }

  return (
    <section className="users-page" data-testid="users-page">
      <div className="page-header">
        <h1>Users</h1>
      </div>
      {status ? (
        <p className="alert alert--success" role="status" data-testid="users-status">
          {status}
        </p>
      ) : null}
      {oneTime ? (
        <OneTimeSecret
          secret={oneTime.password}
          title={
            <>
              One-time password for <strong>{oneTime.email}</strong>:
            </>
          }
          hint="Pass it on to the user in person; they choose their own password at the next sign-in."
          onDone={() => setOneTime(null)}
          testId="one-time-password"
          partsTestId="one-time"
        />
      ) : null}
      {loadError ? (
        <p className="alert alert--error" role="alert">
          Could not load the users: {loadError}
        </p>
      ) : null}
      {users === null && !loadError ? <p role="status">Loading…</p> : null}
      {users ? (
        <table className="table users-table" data-testid="users-table">
          <thead>
            <tr>
              <th scope="col">Email</th>
              <th scope="col">Name</th>
              <th scope="col">Role</th>
              <th scope="col">Subject</th>
              <th scope="col">Active</th>
              <th scope="col">Last sign-in</th>
              <th scope="col">
                <span className="visually-hidden">Actions</span>
              </th>
            </tr>
          </thead>
          <tbody>
            {users.map((user) => (
              <UserRow
                key={user.id}
                user={user}
                self={user.id === me.id}
                editing={editing === user.id}
                error={rowError?.id === user.id ? rowError.text : null}
                onEdit={() => {
                  setRowError(null);
                  setEditing(editing === user.id ? null : user.id);
                }}
                onSave={async (body) => {
                  const ok = await patch(user, body, `${user.email} is updated.`);
                  if (ok) setEditing(null);
                }}
                onToggleActive={() => setPending({ kind: 'active', user })}
                onReset={() => setPending({ kind: 'reset', user })}
                onSignOut={() => setPending({ kind: 'sign-out', user })}
              />
            ))}
          </tbody>
        </table>
      ) : null}

      <CreateUserForm
        onCreated={async (text, generated) => {
          setStatus(text);
          if (generated) setOneTime(generated);
          await reload();
        }}
      />

      {pending?.kind === 'active' ? (
        <ConfirmDialog
          title={pending.user.is_active ? `Deactivate ${pending.user.email}?` : `Reactivate ${pending.user.email}?`}
          confirmLabel={pending.user.is_active ? 'Deactivate' : 'Reactivate'}
          onConfirm={() => void confirmPending()}
          onCancel={() => setPending(null)}
          testId="confirm-active"
          confirmTestId="confirm-active-ok"
        >
          {pending.user.is_active ? (
            <p>They are signed out everywhere at once and cannot sign in until reactivated. Their records stay.</p>
          ) : (
            <p>They can sign in again with their password.</p>
          )}
        </ConfirmDialog>
      ) : null}
      {pending?.kind === 'sign-out' ? (
        <ConfirmDialog
          title={`Sign ${pending.user.email} out everywhere?`}
          confirmLabel="Sign out everywhere"
          onConfirm={() => void confirmPending()}
          onCancel={() => setPending(null)}
          testId="confirm-sign-out"
          confirmTestId="confirm-sign-out-ok"
        >
          <p>Every sign-in of theirs ends at once, on every device. Their account stays; they can sign in again.</p>
        </ConfirmDialog>
      ) : null}
      {pending?.kind === 'reset' ? (
        <ConfirmDialog
          title={`Reset the password of ${pending.user.email}?`}
          confirmLabel="Reset password"
          onConfirm={() => void confirmPending()}
          onCancel={() => setPending(null)}
          testId="confirm-reset"
          confirmTestId="confirm-reset-ok"
        >
          <p>
            Their current password stops working and they are signed out. You get a one-time password to pass on; they
            choose their own at the next sign-in.
          </p>
        </ConfirmDialog>
      ) : null}
    </section>
  );
}

function UserRow({
  user,
  self,
  editing,
  error,
  onEdit,
  onSave,
  onToggleActive,
  onReset,
  onSignOut,
}: {
  user: UserOut;
  self: boolean;
  editing: boolean;
  error: string | null;
  onEdit: () => void;
  onSave: (body: UserUpdate) => Promise<void>;
  onToggleActive: () => void;
  onReset: () => void;
  onSignOut: () => void;
}) {
  const [role, setRole] = useState<Role>(user.role);
  const [code, setCode] = useState(user.subject?.code ?? '');
  useEffect(() => {
    if (editing) {
      setRole(user.role);
      setCode(user.subject?.code ?? '');
    }
  }, [editing, user]);

  function save(event: FormEvent<HTMLFormElement>) {
    event.preventDefault();
    const body: UserUpdate = {};
    if (role !== user.role) body.role = role;
    if (role === 'subject') {
      const trimmed = code.trim();
      if (trimmed !== (user.subject?.code ?? '')) body.subject_code = trimmed === '' ? null : trimmed;
    }
    void onSave(body);
  }

  return (
    <>
      <tr data-testid={`user-row-${user.email}`} className={user.is_active ? undefined : 'row--archived'}>
        <th scope="row">{user.email}</th>
        <td>{user.full_name ?? ''}</td>
        <td data-testid="user-role">{ROLE_LABELS[user.role]}</td>
        <td className="users-table__nowrap" data-testid="user-subject">{user.subject?.code ?? (user.role === 'subject' ? 'Not linked' : '')}</td>
        <td data-testid="user-active">
          <span className={`badge ${user.is_active ? 'badge--active' : 'badge--archived'}`}>{user.is_active ? 'Active' : 'Deactivated'}</span>
        </td>
        <td className="users-table__nowrap">{lastLoginText(user.last_login_at)}</td>
        <td className="users-table__actions">
          <button type="button" className="button" onClick={onEdit} aria-expanded={editing} aria-label={`Edit role and subject of ${user.email}`} data-testid="user-edit">
            Edit
          </button>
          <button type="button" className="button" onClick={onReset} data-testid="user-reset">
            Reset password
          </button>
          <button
            type="button"
            className="button"
            onClick={onSignOut}
            disabled={self || !user.is_active}
            title={self ? 'Use "Sign out everywhere" on your account page' : undefined}
            aria-label={`Sign out ${user.email} everywhere`}
            data-testid="user-sign-out"
          >
            Sign out
          </button>
          <button type="button" className="button" onClick={onToggleActive} disabled={self && user.is_active} title={self ? 'You cannot deactivate yourself' : undefined} data-testid="user-toggle-active">
            {user.is_active ? 'Deactivate' : 'Reactivate'}
          </button>
        </td>
      </tr>
      {editing || error ? (
        <tr className="users-table__detail">
          <td colSpan={7}>
            {error ? (
              <p className="alert alert--error" role="alert" data-testid="user-row-error">
                {error}
              </p>
            ) : null}
            {editing ? (
              <form className="users-edit" onSubmit={save} aria-label={`Role and subject of ${user.email}`}>
                <div className="field field--inline">
                  <label htmlFor={`role-${user.id}`}>Role</label>
                  <select id={`role-${user.id}`} value={role} onChange={(e) => setRole(e.target.value as Role)} data-testid="edit-role">
                    {(Object.keys(ROLE_LABELS) as Role[]).map((r) => (
                      <option key={r} value={r}>
                        {ROLE_LABELS[r]}
                      </option>
                    ))}
                  </select>
                </div>
                {role === 'subject' ? (
                  <div className="field field--inline">
                    <label htmlFor={`code-${user.id}`}>Subject code</label>
                    <input id={`code-${user.id}`} type="text" value={code} onChange={(e) => setCode(e.target.value)} maxLength={32} placeholder="e.g. PT-014" data-testid="edit-subject-code" aria-describedby={`code-hint-${user.id}`} />
                    <span className="field__hint" id={`code-hint-${user.id}`}>
                      Empty: not linked to a subject record.
                    </span>
                  </div>
                ) : user.subject ? (
                  <p className="field__hint">Another role is not linked to a subject record: saving unlinks {user.subject.code}.</p>
                ) : null}
                <button type="submit" className="button button--primary" data-testid="edit-save">
                  Save
                </button>
                <button type="button" className="button button--secondary" onClick={onEdit}>
                  Cancel
                </button>
              </form>
            ) : null}
          </td>
        </tr>
      ) : null}
    </>
  );
}

function CreateUserForm({ onCreated }: { onCreated: (text: string, generated: OneTime | null) => Promise<void> }) {
  const [email, setEmail] = useState('');
  const [name, setName] = useState('');
  const [role, setRole] = useState<Role>('therapist');
  const [code, setCode] = useState('');
  const [generate, setGenerate] = useState(true);
  const [password, setPassword] = useState('');
  const [errors, setErrors] = useState<Record<string, string>>({});
  const [formError, setFormError] = useState<string | null>(null);
  const [busy, setBusy] = useState(false);

  async function onSubmit(event: FormEvent<HTMLFormElement>) {
    event.preventDefault();
    setFormError(null);
    const local: Record<string, string> = {};
    if (!/^[^\s@]+@[^\s@]+$/.test(email.trim())) local.email = 'Enter an email address, like name@clinic.org.';
    if (!generate && (password.length < MIN_PASSWORD || password.length > MAX_PASSWORD)) {
      local.password = `The password must be ${MIN_PASSWORD} to ${MAX_PASSWORD} characters long.`;
    }
    setErrors(local);
    if (Object.keys(local).length > 0) return;
    setBusy(true);
    const created = await call(
      createUser({
        body: {
          email: email.trim(),
          full_name: name.trim() || null,
          role,
          subject_code: role === 'subject' && code.trim() ? code.trim() : null,
          password: generate ? throwawayPassword() : password,
        },
      }),
    );
    if (!created.ok) {
      setBusy(false);
      const [field] = Object.keys(created.error.fields);
      const text = userErrorText(created.error);
      if (field && ['email', 'full_name', 'subject_code', 'password'].includes(field)) setErrors({ [field]: text });
      else setFormError(text);
      return;
    }
    let generated: OneTime | null = null;
    if (generate) {
      // The server makes the one-time password and asks for a new one at first sign-in.
      const reset = await call(resetPassword({ path: { user_id: created.data.id } }));
      if (reset.ok) generated = { email: created.data.email, password: reset.data.password };
      else setFormError(`The user was created, but no one-time password could be made: ${userErrorText(reset.error)} Use "Reset password" in the list.`);
    }
    setBusy(false);
    setEmail('');
    setName('');
    setCode('');
    setPassword('');
    const linked = created.data.subject ? `, linked to ${created.data.subject.code}` : '';
    await onCreated(`${created.data.email} is created (${ROLE_LABELS[created.data.role]}${linked}).`, generated);
  }

  const err = (field: string) =>
    errors[field] ? (
      <p className="field__error" id={`new-${field}-error`} data-testid={`new-${field}-error`}>
        {errors[field]}
      </p>
    ) : null;

  return (
    <form className="users-create" onSubmit={onSubmit} noValidate aria-labelledby="new-user-heading" data-testid="new-user-form">
      <h2 id="new-user-heading">Add a user</h2>
      {formError ? (
        <p className="alert alert--error" role="alert" data-testid="new-user-error">
          {formError}
        </p>
      ) : null}
      <div className="users-create__grid">
        <div className="field">
          <label htmlFor="new-email">Email</label>
          <input id="new-email" type="email" value={email} onChange={(e) => setEmail(e.target.value)} autoComplete="off" aria-invalid={!!errors.email} aria-describedby={errors.email ? 'new-email-error' : undefined} data-testid="new-email" />
          {err('email')}
        </div>
        <div className="field">
          <label htmlFor="new-name">Name</label>
          <input id="new-name" type="text" value={name} onChange={(e) => setName(e.target.value)} maxLength={200} data-testid="new-name" />
          {err('full_name')}
        </div>
        <div className="field">
          <label htmlFor="new-role">Role</label>
          <select id="new-role" value={role} onChange={(e) => setRole(e.target.value as Role)} data-testid="new-role">
            {(Object.keys(ROLE_LABELS) as Role[]).map((r) => (
              <option key={r} value={r}>
                {ROLE_LABELS[r]}
              </option>
            ))}
          </select>
        </div>
        {role === 'subject' ? (
          <div className="field">
            <label htmlFor="new-subject-code">Subject code</label>
            <input id="new-subject-code" type="text" value={code} onChange={(e) => setCode(e.target.value)} maxLength={32} placeholder="e.g. PT-014" aria-invalid={!!errors.subject_code} aria-describedby={`new-subject-code-hint${errors.subject_code ? ' new-subject_code-error' : ''}`} data-testid="new-subject-code" />
            <span className="field__hint" id="new-subject-code-hint">
              The subject record this person trains. Can be set later.
            </span>
            {err('subject_code')}
          </div>
        ) : null}
      </div>
      <fieldset className="users-create__password">
        <legend>Password</legend>
        <label className="checkbox">
          <input type="radio" name="pw-mode" checked={generate} onChange={() => setGenerate(true)} data-testid="new-generate" /> Generate a
          one-time password (shown once; the user chooses their own at first sign-in)
        </label>
        <label className="checkbox">
          <input type="radio" name="pw-mode" checked={!generate} onChange={() => setGenerate(false)} data-testid="new-type-password" /> Type a
          password
        </label>
        {!generate ? (
          <div className="field">
            <label htmlFor="new-password">Password</label>
            <input id="new-password" type="password" autoComplete="new-password" value={password} onChange={(e) => setPassword(e.target.value)} aria-invalid={!!errors.password} aria-describedby={`new-password-hint${errors.password ? ' new-password-error' : ''}`} data-testid="new-password" />
            <span className="field__hint" id="new-password-hint">
              At least {MIN_PASSWORD} characters.
            </span>
            {err('password')}
          </div>
        ) : null}
      </fieldset>
      <button type="submit" className="button button--primary" disabled={busy} data-testid="new-user-submit">
        {busy ? 'Adding…' : 'Add user'}
      </button>
    </form>
  );
}
