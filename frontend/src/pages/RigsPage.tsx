import { useCallback, useEffect, useState, type FormEvent } from 'react';

import { call } from '../api/client';
import {
  assignRigSubject,
  listRigSubjects,
  listRigTokens,
  listSubjects,
  revokeRigToken,
  rotateRigToken,
  unassignRigSubject,
} from '../api/generated/sdk.gen';
import type { RigSubjectOut, RigTokenOut } from '../api/generated/types.gen';
import { ConfirmDialog } from '../components/ConfirmDialog';
import { OneTimeSecret } from '../components/OneTimeSecret';
import { lastLoginText } from './UsersPage';
import './users.css';

interface NewToken {
  rig: string;
  token: string;
}

type Pending = { kind: 'rotate' | 'revoke'; rig: RigTokenOut } | null;

/**
 * /rigs (administrators): each rig's gateway token — active or revoked, when it was
 * issued, when it was last used — with Rotate (a new token, shown once) and Revoke
 * (it stops working at once). The token itself is never stored, only its digest.
 */
export function RigsPage() {
  const [rigs, setRigs] = useState<RigTokenOut[] | null>(null);
  const [loadError, setLoadError] = useState<string | null>(null);
  const [status, setStatus] = useState<string | null>(null);
  const [rowError, setRowError] = useState<{ id: number; text: string } | null>(null);
  const [pending, setPending] = useState<Pending>(null);
  const [fresh, setFresh] = useState<NewToken | null>(null);
  const [open, setOpen] = useState<number | null>(null);

  const reload = useCallback(async () => {
    const result = await call(listRigTokens());
    if (result.ok) {
      setRigs(result.data);
      setLoadError(null);
    } else setLoadError(result.error.message);
  }, []);

  useEffect(() => {
    void reload();
  }, [reload]);

  async function confirmPending() {
    const action = pending;
    setPending(null);
    if (action === null) return;
    const { rig } = action;
    setRowError(null);
    setStatus(null);
    if (action.kind === 'rotate') {
      const result = await call(rotateRigToken({ path: { rig_id: rig.rig_id } }));
      if (!result.ok) {
        setRowError({ id: rig.rig_id, text: result.error.message });
        return;
      }
      setFresh({ rig: rig.rig_name, token: result.data.token });
    } else {
      const result = await call(revokeRigToken({ path: { rig_id: rig.rig_id } }));
      if (!result.ok) {
        setRowError({ id: rig.rig_id, text: result.error.message });
        return;
      }
      setStatus(`The token of ${rig.rig_name} is revoked: its gateway can no longer reach the backend.`);
    }
    await reload();
  }

  return (
    <section className="users-page" data-testid="rigs-page">
      <div className="page-header">
        <h1>Rigs</h1>
      </div>
      <p className="field__hint">
        Each rig&apos;s gateway signs in with its own token (DUET_RIG_TOKEN). It can run the sessions staff schedule for it
        and open sessions for the subjects assigned to it, nothing else. Rotate a token you suspect was seen; revoke the
        token of a rig that was lost or retired.
      </p>
      {status ? (
        <p className="alert alert--success" role="status" data-testid="rigs-status">
          {status}
        </p>
      ) : null}
      {fresh ? (
        <OneTimeSecret
          secret={fresh.token}
          title={
            <>
              New token for <strong>{fresh.rig}</strong> (the old one no longer works):
            </>
          }
          hint="Set it as DUET_RIG_TOKEN on the rig's gateway and restart the gateway."
          onDone={() => setFresh(null)}
          testId="rig-new-token"
          partsTestId="rig-new-token"
        />
      ) : null}
      {loadError ? (
        <p className="alert alert--error" role="alert">
          Could not load the rigs: {loadError}
        </p>
      ) : null}
      {rigs === null && !loadError ? <p role="status">Loading…</p> : null}
      {rigs && rigs.length === 0 ? <p data-testid="rigs-empty">No rigs registered yet (python -m backend rig add NAME).</p> : null}
      {rigs && rigs.length > 0 ? (
        <table className="table users-table" data-testid="rigs-table">
          <thead>
            <tr>
              <th scope="col">Rig</th>
              <th scope="col">Token</th>
              <th scope="col">Issued</th>
              <th scope="col">Last used</th>
              <th scope="col">Assigned subjects</th>
              <th scope="col">
                <span className="visually-hidden">Actions</span>
              </th>
            </tr>
          </thead>
          <tbody>
            {rigs.map((rig) => (
              <RigRow
                key={rig.rig_id}
                rig={rig}
                error={rowError?.id === rig.rig_id ? rowError.text : null}
                onRotate={() => setPending({ kind: 'rotate', rig })}
                onRevoke={() => setPending({ kind: 'revoke', rig })}
                subjectsOpen={open === rig.rig_id}
                onSubjects={() => setOpen(open === rig.rig_id ? null : rig.rig_id)}
                onAssignedChanged={() => void reload()}
              />
            ))}
          </tbody>
        </table>
      ) : null}
      {pending?.kind === 'rotate' ? (
        <ConfirmDialog
          title={`Issue a new token for ${pending.rig.rig_name}?`}
          confirmLabel="Rotate token"
          onConfirm={() => void confirmPending()}
          onCancel={() => setPending(null)}
          testId="confirm-rotate"
          confirmTestId="confirm-rotate-ok"
        >
          <p>
            The current token stops working at once. The new one is shown once: put it in the gateway&apos;s DUET_RIG_TOKEN
            and restart the gateway.
          </p>
        </ConfirmDialog>
      ) : null}
      {pending?.kind === 'revoke' ? (
        <ConfirmDialog
          title={`Revoke the token of ${pending.rig.rig_name}?`}
          confirmLabel="Revoke token"
          onConfirm={() => void confirmPending()}
          onCancel={() => setPending(null)}
          testId="confirm-revoke"
          confirmTestId="confirm-revoke-ok"
        >
          <p>
            Its gateway is refused from its next request: it cannot fetch sessions or upload recordings (it keeps them in
            its outbox). Rotate later to issue a new token.
          </p>
        </ConfirmDialog>
      ) : null}
    </section>
  );
}

function RigRow({
  rig,
  error,
  onRotate,
  onRevoke,
  subjectsOpen,
  onSubjects,
  onAssignedChanged,
}: {
  rig: RigTokenOut;
  error: string | null;
  onRotate: () => void;
  onRevoke: () => void;
  subjectsOpen: boolean;
  onSubjects: () => void;
  onAssignedChanged: () => void;
}) {
  return (
    <>
      <tr data-testid={`rig-row-${rig.rig_name}`}>
        <th scope="row">{rig.rig_name}</th>
        <td data-testid="rig-token-state">{rig.active ? 'Active' : `Revoked ${lastLoginText(rig.revoked_at)}`}</td>
        <td className="users-table__nowrap">{rig.issued_at ? lastLoginText(rig.issued_at) : '—'}</td>
        <td className="users-table__nowrap" data-testid="rig-last-used">
          {lastLoginText(rig.last_used_at)}
        </td>
        <td data-testid="rig-assigned-count">{rig.assigned_subjects ?? 0}</td>
        <td>
          <div className="users-table__actions">
            <button type="button" className="button button--secondary" onClick={onSubjects} aria-expanded={subjectsOpen} data-testid="rig-subjects">
              Subjects
            </button>
            <button type="button" className="button button--secondary" onClick={onRotate} data-testid="rig-rotate">
              {rig.active ? 'Rotate token' : 'Issue new token'}
            </button>
            <button type="button" className="button button--secondary" onClick={onRevoke} disabled={!rig.active} data-testid="rig-revoke">
              Revoke
            </button>
          </div>
        </td>
      </tr>
      {error ? (
        <tr className="users-table__detail">
          <td colSpan={6}>
            <p className="alert alert--error" role="alert" data-testid="rig-row-error">
              {error}
            </p>
          </td>
        </tr>
      ) : null}
      {subjectsOpen ? (
        <tr className="users-table__detail">
          <td colSpan={6}>
            <AssignedSubjects rig={rig} onChanged={onAssignedChanged} />
          </td>
        </tr>
      ) : null}
    </>
  );
}

/**
 * The subjects a rig may open sessions for itself (a batch run, a console start naming the
 * subject without choosing a rig). Sessions staff schedule for the rig need no assignment.
 */
function AssignedSubjects({ rig, onChanged }: { rig: RigTokenOut; onChanged: () => void }) {
  const [items, setItems] = useState<RigSubjectOut[] | null>(null);
  const [code, setCode] = useState('');
  const [error, setError] = useState<string | null>(null);

  const load = useCallback(async () => {
    const result = await call(listRigSubjects({ path: { rig_id: rig.rig_id } }));
    if (result.ok) setItems(result.data);
    else setError(result.error.message);
  }, [rig.rig_id]);

  useEffect(() => {
    void load();
  }, [load]);

  async function assign(e: FormEvent) {
    e.preventDefault();
    setError(null);
    const wanted = code.trim();
    if (!wanted) {
      setError('Subject code: enter the code of the subject to assign.');
      return;
    }
    const found = await call(listSubjects({ query: { q: wanted, page_size: 100 } }));
    if (!found.ok) {
      setError(found.error.message);
      return;
    }
    const subject = found.data.items.find((s) => s.code.toLowerCase() === wanted.toLowerCase());
    if (!subject) {
      setError(`Subject code: there is no active subject with the code ${wanted}.`);
      return;
    }
    const result = await call(assignRigSubject({ path: { rig_id: rig.rig_id, subject_id: subject.id } }));
    if (!result.ok) {
      setError(result.error.message);
      return;
    }
    setCode('');
    await load();
    onChanged();
  }

  async function remove(item: RigSubjectOut) {
    setError(null);
    const result = await call(unassignRigSubject({ path: { rig_id: rig.rig_id, subject_id: item.subject_id } }));
    if (!result.ok) {
      setError(result.error.message);
      return;
    }
    await load();
    onChanged();
  }

  return (
    <div data-testid={`rig-subjects-${rig.rig_name}`}>
      <p className="field__hint">
        {rig.rig_name} may open sessions itself only for these subjects (batch runs, a console start that names a subject
        but no rig). Sessions you schedule for it need no assignment.
      </p>
      {items === null && !error ? <p role="status">Loading…</p> : null}
      {items && items.length === 0 ? <p data-testid="rig-subjects-empty">No subjects assigned.</p> : null}
      {items && items.length > 0 ? (
        <ul data-testid="rig-subjects-list">
          {items.map((item) => (
            <li key={item.subject_id}>
              {item.subject_code}{' '}
              <button type="button" className="button button--secondary" onClick={() => void remove(item)} data-testid={`rig-unassign-${item.subject_code}`}>
                Remove
              </button>
            </li>
          ))}
        </ul>
      ) : null}
      <form className="users-edit" onSubmit={(e) => void assign(e)} noValidate>
        <div className="field">
          <label htmlFor={`rig-assign-code-${rig.rig_id}`}>Subject code</label>
          <input id={`rig-assign-code-${rig.rig_id}`} type="text" value={code} onChange={(e) => setCode(e.target.value)} maxLength={32} data-testid="rig-assign-code" />
        </div>
        <button type="submit" className="button" data-testid="rig-assign-submit">
          Assign
        </button>
      </form>
      {error ? (
        <p className="alert alert--error" role="alert" data-testid="rig-subjects-error">
          {error}
        </p>
      ) : null}
    </div>
  );
}
