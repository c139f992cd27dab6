import { useCallback, useEffect, useRef, useState } from 'react';
import { Link, useSearchParams } from 'react-router';

import { call, getSubject, listSubjects, type Subject } from '../api/client';
import { ConfirmDialog } from '../components/ConfirmDialog';
import { DifficultyPanel } from '../components/DifficultyPanel';
import { FaultBanner } from '../components/FaultBanner';
import { LiveCanvas } from '../components/LiveCanvas';
import { ScoreCard } from '../components/ScoreCard';
import { RomCheckPanel } from './RomCheckPanel';
import { Term } from '../components/Term';
import type { LiveClient } from '../live/client';
import {
  abortSession,
  createSession,
  getSession,
  listRejectedUploads,
  listRigs,
  listSubjectSessions,
  type RejectedUploads,
  type Rig,
  type Session,
} from '../live/api';
import { linkStatusText } from '../live/link';
import { PROTOCOL_TEMPLATES } from '../live/protocol';
import { recordingText } from '../live/recording';
import { activeTerminal, mmss, progressText } from '../live/status';
import { useCountdown, useLiveClient, useLiveSnapshot } from '../live/useLive';
import '../live/live.css';
import './console.css';

/** The schema names the built-in protocol templates (POST /sessions). */
type TemplateName = (typeof PROTOCOL_TEMPLATES)[number];

const PROTOCOL_LABELS: Record<string, string> = {
  'adaptive-demo': 'Adaptive demo (1 practice, 4 × 20 s, difficulty adapts)',
  'quick-demo': 'Quick demo (1 practice, 2 × 20 s)',
  'training-1': 'Training No. 1 (resisted + assisted, 7 × 70 s)',
  'training-2': 'Training No. 2 (assisted, resisted, single-limb, 6 × 70 s)',
  'training-3': 'Training No. 3 (4 patterns × 2 directions, 6 × 20 s)',
};

/** Where the focus goes when the pressed console button disables itself (first enabled wins). */
const NEXT_FOCUS: Record<string, string[]> = {
  'console-start': ['console-pause', 'console-abort', 'console-reset'],
  'console-pause': ['console-resume', 'console-abort'],
  'console-resume': ['console-pause', 'console-abort'],
  'console-abort': ['console-start', 'console-reset'],
  'console-reset': ['console-resume', 'console-start', 'console-abort'],
};

/** Seconds to keep asking the gateway to start a just-scheduled session (it learns of it by heartbeat). */
const SESSION_PICKUP_S = 30;

function fmt(v: number | null | undefined, digits = 2): string {
  return v === null || v === undefined || !Number.isFinite(v) ? '—' : v.toFixed(digits);
}

function romText(s: Subject | undefined): string {
  if (!s) return '—';
  const side = (lo: number | null | undefined, hi: number | null | undefined) =>
    lo === null || lo === undefined || hi === null || hi === undefined ? 'rig defaults' : `${lo}° … ${hi}°`;
  return `left handle ${side(s.rom_left_min_deg, s.rom_left_max_deg)}; right handle ${side(s.rom_right_min_deg, s.rom_right_max_deg)}`;
}

function limitsText(limits: Record<string, number> | undefined): string | null {
  if (!limits) return null;
  const g = (k: string) => (typeof limits[k] === 'number' ? `${limits[k]}°` : '?');
  return `left handle ${g('theta_1_min_deg')} … ${g('theta_1_max_deg')}; right handle ${g('theta_2_min_deg')} … ${g('theta_2_max_deg')}`;
}

/** The chosen rig's rejected uploads with the backend's reasons (newest first). */
function RejectedList({ rejected, live, rigChosen }: { rejected: RejectedUploads | null; live: number | null; rigChosen: boolean }) {
  if (!rigChosen) return <>{live === null ? '—' : live === 0 ? 'none' : `${live} kept on this gateway (choose its rig to see why)`}</>;
  if (!rejected) return <>{live === null ? '—' : String(live)}</>;
  if (rejected.count === 0) return <>none</>;
  const mb = (rejected.bytes / 1e6).toFixed(1);
  return (
    <>
      {`${rejected.count} kept on the rig (${mb} MB)`}
      {rejected.evicted ? `, ${rejected.evicted} oldest deleted to stay under the cap` : ''}
      <ul className="rejected-list" data-testid="rejected-list">
        {rejected.items.slice(0, 10).map((item) => (
          <li key={item.task_id} data-testid="rejected-item">
            <code>{item.task_id.slice(0, 8)}</code> {new Date(item.rejected_at).toLocaleString()}: {item.reason}
          </li>
        ))}
      </ul>
    </>
  );
}

/**
 * /console: the therapist runs the rig. Pick subject, protocol and rig; start,
 * pause, resume, abort; watch the rig's health and the same live view as the
 * subject; reset a latched fault after a confirm step. Keyboard-operable
 * throughout (native controls, a focus-trapped dialog).
 */
export function ConsolePage({ client: injected }: { client?: LiveClient }) {
  const client = useLiveClient(injected);
  const snap = useLiveSnapshot(client);
  const state = snap.state;
  const connected = snap.connection === 'open';
  const left = useCountdown(client, snap);

  const [subjects, setSubjects] = useState<Subject[]>([]);
  const [rigs, setRigs] = useState<Rig[]>([]);
  // `/console?subject=<id>` (the subject page's "Start a session") preselects that subject;
  // choosing another keeps the address in step, so a reload or a shared link says the same.
  const [params, setParams] = useSearchParams();
  const [subjectId, setSubjectIdState] = useState(() => params.get('subject') ?? '');
  const setSubjectId = useCallback(
    (id: string) => {
      setSubjectIdState(id);
      setParams(
        (prev) => {
          const next = new URLSearchParams(prev);
          if (id) next.set('subject', id);
          else next.delete('subject');
          return next;
        },
        { replace: true },
      );
    },
    [setParams],
  );
  const [rigId, setRigId] = useState('');
  const [protocol, setProtocol] = useState<string>('quick-demo');
  const [rejected, setRejected] = useState<RejectedUploads | null>(null);
  const [session, setSession] = useState<Session | null>(null);
  const [pickupUntil, setPickupUntil] = useState<number | null>(null);
  const [status, setStatus] = useState<string | null>(null);
  const [apiError, setApiError] = useState<string | null>(null);
  const [confirmReset, setConfirmReset] = useState(false);
  const [scheduled, setScheduled] = useState<Session[]>([]);
  const [scheduledId, setScheduledId] = useState('');

  // Sessions already scheduled for this subject (e.g. from the dashboard) can be run as they are.
  useEffect(() => {
    setScheduled([]);
    setScheduledId('');
    if (!subjectId) return;
    let cancelled = false;
    void call(listSubjectSessions({ path: { subject_id: Number(subjectId) } })).then((r) => {
      if (!cancelled && r.ok) setScheduled(r.data.filter((x) => x.status === 'scheduled'));
    });
    return () => {
      cancelled = true;
    };
  }, [subjectId]);

  useEffect(() => {
    const wanted = params.get('subject');
    void call(listSubjects({ query: { page_size: 100 } })).then(async (r) => {
      if (!r.ok) {
        setApiError(`Subjects: ${r.error.message}`);
        return;
      }
      let items = r.data.items;
      // A preselected subject beyond the first page (or archived) is fetched on its own.
      if (wanted && /^\d+$/.test(wanted) && !items.some((x) => String(x.id) === wanted)) {
        const one = await call(getSubject({ path: { subject_id: Number(wanted) } }));
        if (one.ok) items = [...items, one.data];
        else {
          setSubjectIdState('');
          setApiError(`Subject ${wanted}: ${one.error.message}`);
        }
      }
      setSubjects(items);
    });
    void call(listRigs()).then((r) => {
      if (r.ok) {
        setRigs(r.data);
        const online = r.data.find((rig) => rig.online);
        if (online) setRigId(String(online.id));
      } else setApiError(`Rigs: ${r.error.message}`);
    });
    // Only on arrival: later changes of the query are this page's own (setSubjectId).
    // eslint-disable-next-line react-hooks/exhaustive-deps -- params read once, on arrival (above)
  }, []);

  // Registered rigs' online flags come from their heartbeats to the backend: keep them current
  // (a restarted gateway comes back online, a dead one goes offline within the backend's window).
  useEffect(() => {
    const id = setInterval(() => {
      void call(listRigs()).then((r) => {
        if (r.ok) setRigs(r.data);
      });
    }, 10_000);
    return () => clearInterval(id);
  }, []);

  const subject = subjects.find((s) => String(s.id) === subjectId);
  const p = state?.protocol;
  const running = p?.status === 'running' || p?.status === 'paused' || p?.status === 'faulted';
  const rejectedCount = state?.outbox.rejected ?? null;
  const rig = rigs.find((r) => String(r.id) === rigId);

  // Uploads the backend refused, as the rig's gateway reports them with its heartbeats
  // (kept on the rig with the reason): fetched for the chosen rig, again when the count moves.
  useEffect(() => {
    setRejected(null);
    if (!rigId) return;
    let cancelled = false;
    const load = () =>
      void call(listRejectedUploads({ path: { rig_id: Number(rigId) } })).then((r) => {
        if (!cancelled && r.ok) setRejected(r.data);
      });
    load();
    const id = setInterval(load, 10_000);
    return () => {
      cancelled = true;
      clearInterval(id);
    };
  }, [rigId, rejectedCount]);

  // The last recorded session, watched in the backend: if its gateway dies mid-run the
  // backend marks it interrupted (heartbeat timeout), and the therapist is told here.
  const [watchId, setWatchId] = useState<string | null>(null);
  const [watched, setWatched] = useState<Session | null>(null);
  useEffect(() => {
    if (session) setWatchId(session.id);
  }, [session]);
  useEffect(() => {
    if (p?.recorded && p.session_id) setWatchId(p.session_id);
  }, [p?.recorded, p?.session_id]);
  useEffect(() => {
    setWatched(null);
    if (!watchId) return;
    let cancelled = false;
    const load = () =>
      void call(getSession({ path: { session_id: watchId } })).then((r) => {
        if (!cancelled && r.ok) setWatched(r.data);
      });
    const id = setInterval(load, 10_000);
    return () => {
      cancelled = true;
      clearInterval(id);
    };
  }, [watchId]);

  // Said before Start: a run with a subject is always recorded; without one it is practice.
  // A dead gateway's last state is not a run in progress (the rig panel says offline).
  const recording = recordingText(p, running && connected, Boolean(scheduledId), subject?.code, rig?.name);

  const runningText = session ? `Session ${session.id.slice(0, 8)} running.` : null;
  // A scheduled session reaches the gateway with its next heartbeat: keep asking until it runs.
  useEffect(() => {
    if (pickupUntil === null || !session) return;
    if (running) {
      setPickupUntil(null);
      setStatus(runningText);
      return;
    }
    const id = setInterval(() => {
      if (Date.now() > pickupUntil) {
        setPickupUntil(null);
        setStatus(null);
        setApiError('The rig did not pick up the session. Is its gateway connected to this backend?');
        return;
      }
      client.clearError();
      client.send({ type: 'start_protocol', protocol: session.protocol_name, session_id: session.id });
    }, 1000);
    return () => clearInterval(id);
  }, [pickupUntil, session, running, client, runningText]);

  const start = useCallback(async () => {
    setApiError(null);
    client.clearError();
    setWatchId(null);
    const chosen = scheduled.find((x) => x.id === scheduledId);
    if (chosen) {
      setSession(chosen);
      setStatus('Waiting for the rig to pick up the session…');
      client.send({ type: 'start_protocol', protocol: chosen.protocol_name, session_id: chosen.id });
      setPickupUntil(Date.now() + SESSION_PICKUP_S * 1000);
      return;
    }
    if (subjectId && rigId) {
      // A subject is named: the run is always recorded as a session (scheduled here, audited
      // as this therapist; the rig picks it up with its next heartbeat).
      setStatus('Scheduling the session…');
      const r = await call(
        createSession({ body: { subject_id: Number(subjectId), rig_id: Number(rigId), protocol_name: protocol as TemplateName } }),
      );
      if (!r.ok) {
        setStatus(null);
        setApiError(`Could not schedule the session: ${r.error.message}`);
        return;
      }
      setSession(r.data);
      setStatus('Waiting for the rig to pick up the session…');
      client.send({ type: 'start_protocol', protocol: r.data.protocol_name, session_id: r.data.id });
      setPickupUntil(Date.now() + SESSION_PICKUP_S * 1000);
      return;
    }
    setSession(null);
    // With a subject but no registered rig chosen, the gateway has its backend record the
    // session (it refuses when it has none); without a subject it is a practice run.
    const sent = client.send(
      subjectId ? { type: 'start_protocol', protocol, subject_id: subjectId } : { type: 'start_protocol', protocol },
    );
    setStatus(sent ? `Starting ${protocol}${subjectId ? '' : ' (practice, not recorded)'}…` : 'Not connected to the rig.');
  }, [client, subjectId, rigId, protocol, scheduled, scheduledId]);

  const abort = useCallback(async () => {
    setPickupUntil(null);
    const sent = client.send({ type: 'stop' });
    let text = sent ? 'Stopped.' : 'Not connected to the rig.';
    if (session) {
      // The gateway reports the stop to the backend at the same moment; a
      // transient server error (e.g. a busy database) is worth a retry or two.
      let r = await call(abortSession({ path: { session_id: session.id } }));
      for (let i = 0; i < 3 && !r.ok && (r.error.status === 0 || r.error.status >= 500); i++) {
        await new Promise((resolve) => setTimeout(resolve, 400 * (i + 1)));
        r = await call(abortSession({ path: { session_id: session.id } }));
      }
      if (r.ok) text += ` Session ${session.id.slice(0, 8)} aborted.`;
      else if (r.error.status === 409) text += ' Session already closed.';
      else {
        // The gateway may have closed it meanwhile (it reports the stop itself).
        const now = await call(getSession({ path: { session_id: session.id } }));
        if (now.ok && (now.data.status === 'aborted' || now.data.status === 'completed')) text += ' Session already closed.';
        else setApiError(`Could not mark the session aborted: ${r.error.message}`);
      }
      setSession(null);
    }
    setStatus(text);
  }, [client, session]);

  const rigError = snap.error;
  const interrupted = watched?.status === 'interrupted' ? watched : null;
  // "Session … running." must not outlive the run: an interruption (or the run's end)
  // replaces it, so the therapist never reads "running" under "interrupted".
  useEffect(() => {
    if (interrupted || !running) setStatus((current) => (current === runningText ? null : current));
    // "Starting …" is answered once the run is under way (the step line says what runs).
    if (running) setStatus((current) => (current?.startsWith('Starting ') ? null : current));
  }, [interrupted, running, runningText]);
  const loop = state?.loop;
  const comms = loop?.comms;
  const pickingUp = pickupUntil !== null;
  // The recorded session running now, or the one that just finished: its report is one link away.
  const reportId = (p?.recorded && p.session_id) || session?.id || watchId;

  const startDisabled = !connected || running || pickingUp || Boolean(snap.fault);
  const pauseDisabled = !connected || p?.status !== 'running';
  const resumeDisabled = !connected || (p?.status !== 'paused' && p?.status !== 'faulted') || Boolean(snap.fault);
  const abortDisabled = !connected || (!running && !pickingUp);
  const resetDisabled = !connected || !snap.fault;

  // Keyboard users: a button that disables itself once pressed (Start, Pause, Resume,
  // Abort) would drop the focus to the page; it moves to the control that comes next
  // instead (Start → Pause, Pause → Resume, Resume → Pause, Abort → Start, …).
  const buttonsRef = useRef<HTMLDivElement>(null);
  const lastButton = useRef<string | null>(null);
  useEffect(() => {
    const box = buttonsRef.current;
    const last = lastButton.current;
    if (!box || !last) return;
    const active = document.activeElement;
    // (A browser drops the focus of a disabled button to the page; jsdom keeps it on it.)
    if (active && active !== document.body && !(active instanceof HTMLButtonElement && active.disabled)) return;
    const from = box.querySelector<HTMLButtonElement>(`[data-testid="${last}"]`);
    if (!from || !from.disabled) return;
    const order = NEXT_FOCUS[last] ?? [];
    for (const id of order) {
      const next = box.querySelector<HTMLButtonElement>(`[data-testid="${id}"]`);
      if (next && !next.disabled) {
        next.focus();
        return;
      }
    }
  });

  return (
    <section className="console" aria-labelledby="console-heading">
      <div className="page-header console__header">
        <div>
          <h1 id="console-heading">Rig console</h1>
          <p className="meta" data-testid="connection" data-state={snap.connection}>
            {linkStatusText(snap, { detail: true, rigName: `Connected to ${snap.hello?.rig === 'sim' ? 'the simulator' : 'the rig'}` })}
          </p>
        </div>
        {/* First control of the page (skip link, then Tab): the stop is never far. */}
        <button
          type="button"
          className="stop-button stop-button--small console__estop"
          data-testid="console-estop"
          title="Emergency stop: the rig stops and frees both handles"
          onClick={() => client.estop('button')}
        >
          <span aria-hidden="true">■ </span>E-stop
        </button>
      </div>

      <FaultBanner
        fault={snap.fault}
        faults={snap.faults}
        hint="Both handles are free. Check the subject, bring both handles to rest, then reset."
        actions={
          // Next to the cause (one Tab from the e-stop), as well as with the run's buttons.
          <button type="button" className="button button--secondary" data-testid="fault-reset" disabled={resetDisabled} onClick={() => setConfirmReset(true)}>
            Reset fault…
          </button>
        }
      />
      {apiError ? (
        <p className="alert alert--error" role="alert" data-testid="console-error">
          {apiError}
        </p>
      ) : null}
      {interrupted ? (
        <p className="alert alert--error" role="alert" data-testid="session-interrupted">
          Session {interrupted.id.slice(0, 8)} interrupted
          {interrupted.interrupted_at ? ` at ${new Date(interrupted.interrupted_at).toLocaleTimeString()}` : ''}: {interrupted.status_reason ?? 'the rig stopped reporting'}.
          The tasks it finished are kept.
        </p>
      ) : null}
      {rigError && !(pickingUp && rigError.field === 'session_id') ? (
        <p className="alert alert--error" role="alert" data-testid="rig-error">
          The rig refused {rigError.command ?? 'a command'}: {rigError.message}
        </p>
      ) : null}
      <p className="status" role="status" data-testid="console-status">
        {status ?? ''}
      </p>

      <div className="console__grid">
        <form
          className="console__setup"
          aria-label="Session setup"
          onSubmit={(e) => {
            e.preventDefault();
            void start();
          }}
        >
          <div className="field">
            <label htmlFor="console-subject">Subject</label>
            <select id="console-subject" data-testid="console-subject" value={subjectId} onChange={(e) => setSubjectId(e.target.value)}>
              <option value="">— none (demo) —</option>
              {subjects.map((s) => (
                <option key={s.id} value={String(s.id)}>
                  {s.code}
                </option>
              ))}
            </select>
            <p className="field__hint" data-testid="position-limits">
              Position limits: {limitsText(session?.position_limits ?? scheduled.find((x) => x.id === scheduledId)?.position_limits) ?? romText(subject)}
            </p>
            {subject ? (
              <p className="console__link">
                <Link to={`/subjects/${subject.id}`} data-testid="console-subject-link">
                  {subject.code}: subject page
                </Link>
              </p>
            ) : null}
          </div>
          {scheduled.length ? (
            <div className="field">
              <label htmlFor="console-scheduled">Scheduled session</label>
              <select id="console-scheduled" data-testid="console-scheduled" value={scheduledId} onChange={(e) => setScheduledId(e.target.value)}>
                <option value="">— start a new one —</option>
                {scheduled.map((x) => (
                  <option key={x.id} value={x.id}>
                    {x.protocol_name} · {new Date(x.created_at).toLocaleString()} · rig {rigs.find((r) => r.id === x.rig_id)?.name ?? x.rig_id}
                  </option>
                ))}
              </select>
            </div>
          ) : null}
          <div className="field">
            <label htmlFor="console-protocol">Protocol</label>
            <select id="console-protocol" data-testid="console-protocol" value={protocol} disabled={Boolean(scheduledId)} onChange={(e) => setProtocol(e.target.value)}>
              {PROTOCOL_TEMPLATES.map((name) => (
                <option key={name} value={name}>
                  {PROTOCOL_LABELS[name] ?? name}
                </option>
              ))}
            </select>
          </div>
          <div className="field">
            <label htmlFor="console-rig">Rig</label>
            <select id="console-rig" data-testid="console-rig" value={rigId} onChange={(e) => setRigId(e.target.value)}>
              <option value="">— this gateway only —</option>
              {rigs.map((r) => (
                <option key={r.id} value={String(r.id)}>
                  {r.name} {r.online ? '(online)' : '(offline)'}
                </option>
              ))}
            </select>
          </div>
          <p
            className={recording.recorded ? 'recording-note' : 'recording-note recording-note--practice'}
            data-testid="console-recording"
            data-recorded={recording.recorded ? 'true' : 'false'}
          >
            {recording.text}
          </p>
          <div
            className="console__buttons"
            ref={buttonsRef}
            onFocus={(e) => {
              const id = (e.target as HTMLElement).dataset.testid;
              if (id) lastButton.current = id;
            }}
          >
            <button type="submit" className="button button--primary" data-testid="console-start" disabled={startDisabled}>
              Start
            </button>
            <button type="button" className="button" data-testid="console-pause" disabled={pauseDisabled} onClick={() => client.send({ type: 'pause' })}>
              Pause
            </button>
            <button type="button" className="button" data-testid="console-resume" disabled={resumeDisabled} onClick={() => client.send({ type: 'resume' })}>
              Resume
            </button>
            <button type="button" className="button button--secondary" data-testid="console-abort" disabled={abortDisabled} onClick={() => void abort()}>
              Abort
            </button>
            <button type="button" className="button button--secondary" data-testid="console-reset" disabled={resetDisabled} onClick={() => setConfirmReset(true)}>
              Reset fault…
            </button>
          </div>
        </form>

        <div className="console__live">
          <LiveCanvas client={client} cueTerminal={activeTerminal(state?.direction)} className="live-canvas live-canvas--console" />
          <p className="console__step" data-testid="console-step">
            {p ? `${p.protocol ?? 'No protocol'} · ${p.status} · ${p.step}${left !== null ? ` · ${mmss(left)}` : ''}` : '—'}
            {progressText(p) ? ` · ${progressText(p)}` : ''}
          </p>
          {reportId ? (
            <p className="console__link">
              <Link to={`/sessions/${reportId}/report`} data-testid="console-report-link">
                {running ? 'Report of this session (so far)' : 'Report of the last session'}
              </Link>
            </p>
          ) : null}
          {snap.score ? <ScoreCard score={snap.score} /> : null}
          <DifficultyPanel protocol={p} last={snap.difficulty} />
        </div>

        <section className="console__rig" aria-labelledby="rig-heading">
          <h2 id="rig-heading">Rig</h2>
          <dl className="facts">
            <dt>Lifecycle</dt>
            {/* The last state of a gateway that is gone says nothing about the rig now. */}
            <dd data-testid="rig-state">{connected ? state?.rig_state ?? '—' : 'offline (no link to the gateway)'}</dd>
            <dt>Protocol</dt>
            <dd data-testid="protocol-status">{p?.status ?? '—'}</dd>
            <dt>Master side</dt>
            <dd data-testid="rig-master">{state?.master ? (state.master === 1 ? '1 (left)' : '2 (right)') : 'none'}</dd>
            <dt>Mode</dt>
            <dd>{state?.mode ? `${state.mode}, ${state.direction ?? '—'}, ${state.pattern ?? '—'}` : '—'}</dd>
            <dt>Latched fault</dt>
            <dd data-testid="rig-fault">{snap.fault ? `${snap.fault.reason} [${snap.fault.code}]${snap.fault.detail ? ` (${snap.fault.detail})` : ''}` : 'none'}</dd>
            <dt>Outbox</dt>
            <dd data-testid="rig-outbox">
              {state ? `${state.outbox.count} waiting${state.outbox.oldest_age_s !== null ? `, oldest ${fmt(state.outbox.oldest_age_s, 0)} s` : ''}` : '—'}
            </dd>
            <dt>Rejected uploads</dt>
            <dd data-testid="rig-rejected">
              <RejectedList rejected={rejected} live={rejectedCount} rigChosen={Boolean(rigId)} />
            </dd>
            <dt>Registered rigs</dt>
            <dd>{rigs.length ? rigs.map((r) => `${r.name}${r.online ? ' ●online' : ' ○offline'}`).join(', ') : 'none'}</dd>
          </dl>
          {/* Loop and link counters are for whoever looks after the rig: behind a detail. */}
          <details className="rig-health" data-testid="rig-health">
            <summary data-testid="rig-health-summary">Rig health</summary>
            <dl className="facts">
              <dt>
                <Term id="overruns" />
              </dt>
              <dd data-testid="rig-overruns">{loop ? String(loop.overruns) : '—'}</dd>
              <dt>Loop</dt>
              <dd data-testid="rig-loop">
                {loop ? `${loop.ticks} ticks, ${loop.overruns} overruns, lateness p99 ${fmt(loop.lateness_p99_ms)} ms` : '—'}
              </dd>
              <dt>Comms</dt>
              <dd data-testid="rig-comms">
                {comms
                  ? `${comms.frames} frames, CRC ${comms.crc_errors}, framing ${comms.framing_errors}, gaps ${comms.seq_gaps}, lost ${comms.frames_lost}, stale ${comms.stale}`
                  : '—'}
              </dd>
            </dl>
          </details>
        </section>
      </div>

      <RomCheckPanel client={client} snap={snap} subject={subject} protocolRunning={running || pickingUp} />

      {confirmReset ? (
        <ConfirmDialog
          title="Reset the latched fault?"
          confirmLabel="Reset now"
          testId="reset-dialog"
          confirmTestId="reset-confirm"
          onCancel={() => setConfirmReset(false)}
          onConfirm={() => {
            setConfirmReset(false);
            client.send({ type: 'reset', confirm: true });
            setStatus('Reset requested: the rig accepts it only with both handles at rest inside their limits.');
          }}
        >
          <p>
            Fault: <strong>{snap.fault?.reason ?? '—'}</strong>
          </p>
          <p>Check the subject first. Both handles must be at rest and inside their limits, or the rig refuses.</p>
        </ConfirmDialog>
      ) : null}
    </section>
  );
}
