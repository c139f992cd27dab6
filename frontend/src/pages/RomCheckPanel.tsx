import { useEffect, useState } from 'react';

import { call, createAssessment, updateSubject, type Subject } from '../api/client';
import { ConfirmDialog } from '../components/ConfirmDialog';
import type { LiveClient, LiveSnapshot } from '../live/client';
import { ROM_CHECK_MIN_SPAN_DEG, type RomCheckMessage } from '../live/protocol';

type Side = RomCheckMessage['side'];
type Method = RomCheckMessage['method'];

const METHOD_TEXT: Record<Method, string> = {
  passive: 'passive: you move the handle to each end',
  active: 'active: the subject moves it',
};

function deg(v: number | null | undefined): string {
  return v === null || v === undefined || !Number.isFinite(v) ? '—' : `${v.toFixed(1)}°`;
}

/** The check's extremes as the assessment stores them (one decimal, as shown). */
function rounded(v: number): number {
  return Math.round(v * 10) / 10;
}

function today(): string {
  const d = new Date();
  const pad = (n: number) => String(n).padStart(2, '0');
  return `${d.getFullYear()}-${pad(d.getMonth() + 1)}-${pad(d.getDate())}`;
}

/**
 * Range-of-motion check on the rig (issue 16 item 1), in the console.
 *
 * The therapist picks the handle and the method and starts the check; the gateway
 * opens the mirroring loop (neither handle is driven) and tracks the handle's
 * extremes inside the rig's hard limits; this panel shows the live angle and the
 * extremes, and once captured saves them as an assessment of the chosen subject
 * (REST, from this browser) and, only after a confirm step, applies them as the
 * subject's range of motion (the rig's position limits in later sessions).
 */
export function RomCheckPanel({
  client,
  snap,
  subject,
  protocolRunning,
}: {
  client: LiveClient;
  snap: LiveSnapshot;
  subject: Subject | undefined;
  protocolRunning: boolean;
}) {
  const [side, setSide] = useState<Side>('left');
  const [method, setMethod] = useState<Method>('passive');
  const [assessor, setAssessor] = useState('');
  const [saved, setSaved] = useState<{ id: number; check: RomCheckMessage } | null>(null);
  const [applied, setApplied] = useState(false);
  const [confirmApply, setConfirmApply] = useState(false);
  const [busy, setBusy] = useState(false);
  const [error, setError] = useState<string | null>(null);

  const check = snap.romCheck;
  // The handle's angle now, from the 1 kHz stream at 10 Hz (the check's own messages
  // stop when it ends, and a faulted handle keeps moving).
  const terminal = check?.side === 'right' ? 'theta_2' : 'theta_1';
  const [liveAngle, setLiveAngle] = useState<number | null>(null);
  useEffect(() => {
    if (!check) return;
    const read = () => {
      const v = client.ring.length ? client.ring.last(terminal) : NaN;
      setLiveAngle(Number.isFinite(v) ? v : null);
    };
    read();
    const id = setInterval(read, 100);
    return () => clearInterval(id);
  }, [client, check, terminal]);
  const connected = snap.connection === 'open';
  const running = check?.status === 'running';
  const captured = check?.status === 'captured' ? check : null;
  // A new capture replaces what was saved from the last one.
  useEffect(() => {
    if (captured && saved && saved.check !== captured) {
      setSaved(null);
      setApplied(false);
    }
  }, [captured, saved]);
  useEffect(() => {
    if (running) setError(null);
  }, [running]);

  const rigError = snap.error && snap.error.command?.startsWith('rom_check') ? snap.error : null;
  const startDisabled = !connected || running || protocolRunning || Boolean(snap.fault);

  const start = () => {
    client.clearError();
    setSaved(null);
    setApplied(false);
    setError(null);
    client.send({ type: 'rom_check_start', side, method });
  };

  const body = (c: RomCheckMessage) => {
    const lo = rounded(c.min_deg ?? 0);
    const hi = rounded(c.max_deg ?? 0);
    return c.side === 'left' ? { rom_left_min_deg: lo, rom_left_max_deg: hi } : { rom_right_min_deg: lo, rom_right_max_deg: hi };
  };

  const save = async () => {
    if (!captured || !subject) return;
    if (!assessor.trim()) {
      setError('Assessor: give the name of who did the check.');
      return;
    }
    setBusy(true);
    setError(null);
    const r = await call(
      createAssessment({
        path: { subject_id: subject.id },
        body: { assessed_on: today(), assessor: assessor.trim(), rom_method: captured.method, ...body(captured) },
      }),
    );
    setBusy(false);
    if (r.ok) setSaved({ id: r.data.id, check: captured });
    else setError(`Could not save the assessment: ${r.error.message}`);
  };

  const apply = async () => {
    if (!saved || !subject) return;
    setBusy(true);
    setError(null);
    const r = await call(updateSubject({ path: { subject_id: subject.id }, body: body(saved.check) }));
    setBusy(false);
    if (r.ok) setApplied(true);
    else setError(`Could not apply the range of motion: ${r.error.message}`);
  };

  const span = captured && captured.min_deg !== null && captured.max_deg !== null ? captured.max_deg - captured.min_deg : null;

  return (
    <section className="console__rom" aria-labelledby="rom-heading" data-testid="rom-panel">
      <h2 id="rom-heading">Range-of-motion check</h2>
      <p className="field__hint">
        Both handles are free during the check (the motors do not push). The rig's own limits stay in force: past them it stops with a fault.
      </p>
      <div className="rom-check__controls">
        <div className="field">
          <label htmlFor="rom-side">Handle</label>
          <select id="rom-side" data-testid="rom-side" value={side} disabled={running} onChange={(e) => setSide(e.target.value as Side)}>
            <option value="left">Left</option>
            <option value="right">Right</option>
          </select>
        </div>
        <div className="field">
          <label htmlFor="rom-method">Method</label>
          <select id="rom-method" data-testid="rom-method" value={method} disabled={running} onChange={(e) => setMethod(e.target.value as Method)}>
            <option value="passive">{METHOD_TEXT.passive}</option>
            <option value="active">{METHOD_TEXT.active}</option>
          </select>
        </div>
      </div>
      <div className="console__buttons">
        <button type="button" className="button button--primary" data-testid="rom-start" disabled={startDisabled} onClick={start}>
          Start check
        </button>
        <button type="button" className="button" data-testid="rom-capture" disabled={!connected || !running} onClick={() => client.send({ type: 'rom_check_capture' })}>
          Capture
        </button>
        <button type="button" className="button button--secondary" data-testid="rom-cancel" disabled={!connected || !running} onClick={() => client.send({ type: 'rom_check_cancel' })}>
          Cancel check
        </button>
      </div>
      {protocolRunning ? <p className="note">A protocol is running: the check waits until it ends.</p> : null}
      {check ? (
        <dl className="facts" data-testid="rom-readout" data-status={check.status}>
          <dt>Check</dt>
          <dd data-testid="rom-status">
            {check.side} handle, {check.method}: {check.status}
          </dd>
          <dt>Angle now</dt>
          <dd data-testid="rom-angle">{deg(liveAngle ?? check.angle_deg)}</dd>
          <dt>Smallest angle</dt>
          <dd data-testid="rom-min">{deg(check.min_deg)}</dd>
          <dt>Largest angle</dt>
          <dd data-testid="rom-max">{deg(check.max_deg)}</dd>
          <dt>Rig limits</dt>
          <dd>
            {deg(check.limit_min_deg)} … {deg(check.limit_max_deg)}
          </dd>
        </dl>
      ) : null}
      {check?.status === 'faulted' ? (
        <p className="alert alert--error" role="alert" data-testid="rom-faulted">
          Check stopped: {check.message ?? 'the rig latched a fault'}
        </p>
      ) : null}
      {rigError ? (
        <p className="alert alert--error" role="alert" data-testid="rom-error">
          {rigError.field ? `${rigError.field}: ` : ''}
          {rigError.message}
        </p>
      ) : null}
      {captured ? (
        <div className="rom-check__result" data-testid="rom-result">
          <p>
            Captured: {captured.side} handle {deg(captured.min_deg)} to {deg(captured.max_deg)} (range {deg(span)}, at least {ROM_CHECK_MIN_SPAN_DEG}° needed),{' '}
            {captured.method}.
          </p>
          {subject ? (
            <>
              <div className="field">
                <label htmlFor="rom-assessor">Assessor</label>
                <input id="rom-assessor" type="text" data-testid="rom-assessor" value={assessor} maxLength={200} onChange={(e) => setAssessor(e.target.value)} />
              </div>
              <div className="console__buttons">
                <button type="button" className="button button--primary" data-testid="rom-save" disabled={busy || Boolean(saved)} onClick={() => void save()}>
                  Save as assessment of {subject.code}
                </button>
                <button type="button" className="button" data-testid="rom-apply" disabled={busy || !saved || applied} onClick={() => setConfirmApply(true)}>
                  Apply as {subject.code}'s range of motion…
                </button>
              </div>
            </>
          ) : (
            <p className="note" data-testid="rom-no-subject">
              Choose the subject above to save this check as an assessment.
            </p>
          )}
          {saved ? (
            <p className="status" role="status" data-testid="rom-saved">
              Saved as assessment {saved.id} of {subject?.code}.{' '}
              {applied ? `Applied: ${subject?.code}'s ${saved.check.side} range of motion is now ${deg(rounded(saved.check.min_deg ?? 0))} to ${deg(rounded(saved.check.max_deg ?? 0))}.` : 'Not yet applied as the subject\'s range of motion.'}
            </p>
          ) : null}
        </div>
      ) : null}
      {error ? (
        <p className="alert alert--error" role="alert" data-testid="rom-save-error">
          {error}
        </p>
      ) : null}
      {confirmApply && saved && subject ? (
        <ConfirmDialog
          title={`Apply as ${subject.code}'s range of motion?`}
          confirmLabel="Apply"
          testId="rom-apply-dialog"
          confirmTestId="rom-apply-confirm"
          onCancel={() => setConfirmApply(false)}
          onConfirm={() => {
            setConfirmApply(false);
            void apply();
          }}
        >
          <p>
            {saved.check.side === 'left' ? 'Left' : 'Right'} handle: <strong>{deg(rounded(saved.check.min_deg ?? 0))} to {deg(rounded(saved.check.max_deg ?? 0))}</strong>.
          </p>
          <p>The rig's position limits for {subject.code}'s next sessions follow this range. The other handle keeps its range.</p>
        </ConfirmDialog>
      ) : null}
    </section>
  );
}
