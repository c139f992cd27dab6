import { useCallback, useEffect, useState } from 'react';

import { call } from '../api/client';
import {
  listRigTokensApiV1RigsTokensGet as listRigTokens,
  revokeRigTokenApiV1RigsRigIdTokenRevokePost as revokeRigToken,
  rotateRigTokenApiV1RigsRigIdTokenRotatePost as rotateRigToken,
} from '../api/generated/sdk.gen';
import type { RigTokenOut } from '../api/generated/types.gen';
import { ConfirmDialog } from '../components/ConfirmDialog';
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
      {fresh ? <OneTimeToken value={fresh} onDone={() => setFresh(null)} /> : null}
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

function RigRow({ rig, error, onRotate, onRevoke }: { rig: RigTokenOut; error: string | null; onRotate: () => void; onRevoke: () => void }) {
  return (
    <>
      <tr data-testid={`rig-row-${rig.rig_name}`}>
        <th scope="row">{rig.rig_name}</th>
        <td data-testid="rig-token-state">{rig.active ? 'Active' : `Revoked ${lastLoginText(rig.revoked_at)}`}</td>
        <td className="users-table__nowrap">{rig.issued_at ? lastLoginText(rig.issued_at) : '—'}</td>
        <td className="users-table__nowrap" data-testid="rig-last-used">
          {lastLoginText(rig.last_used_at)}
        </td>
        <td>{rig.assigned_subjects ?? 0}</td>
        <td>
          <div className="users-table__actions">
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
    </>
  );
}

/** A new rig token, shown once with a copy button (like the Users page's one-time password). */
function OneTimeToken({ value, onDone }: { value: NewToken; onDone: () => void }) {
  const [copied, setCopied] = useState(false);
  async function copy() {
    try {
      await navigator.clipboard.writeText(value.token);
      setCopied(true);
    } catch {
      setCopied(false);
    }
  }
  return (
    <div className="alert one-time" role="status" data-testid="rig-new-token">
      <p>
        New token for <strong>{value.rig}</strong> (the old one no longer works):
      </p>
      <p className="one-time__row">
        <code data-testid="rig-new-token-value">{value.token}</code>
        <button type="button" className="button" onClick={() => void copy()} data-testid="rig-new-token-copy">
          {copied ? 'Copied' : 'Copy'}
        </button>
      </p>
      <p className="field__hint">
        It will not be shown again. Set it as DUET_RIG_TOKEN on the rig&apos;s gateway and restart the gateway.
      </p>
      <button type="button" className="button button--secondary" onClick={onDone} data-testid="rig-new-token-done">
        Done
      </button>
    </div>
  );
}
