import { useCallback, useEffect, useMemo, useRef, useState } from 'react';
import { Link } from 'react-router';

import { call } from '../api/client';
import { myTraining as readMyTraining } from '../api/generated/sdk.gen';
import { useOptionalAuth, useOptionalUser } from '../auth';
import { CalmStopNotice, FaultBanner } from '../components/FaultBanner';
import { LiveCanvas } from '../components/LiveCanvas';
import { NextTaskNote } from '../components/DifficultyPanel';
import { ScoreCard } from '../components/ScoreCard';
import { StopButton } from '../components/StopButton';
import { Beeper } from '../live/audio';
import type { LiveClient } from '../live/client';
import { GamepadStop, InputDriver } from '../live/input';
import { linkBanner, linkStatusText, type LinkState } from '../live/link';
import type { LiveRenderer } from '../live/renderer';
import {
  activeTerminal,
  mmss,
  patientFaultText,
  progressText,
  protocolLoaded,
  screenFor,
  shownDriver,
  visibleNote,
  wholeSeconds,
  type DriverChoice,
  type DriverRequest,
  type TransientNote,
} from '../live/status';
import { useCountdown, useLiveClient, useLiveSnapshot } from '../live/useLive';
import '../live/live.css';
import './training-roles.css';

/** Said to the person training when the rig runs somebody else's session. */
export const OTHER_TRAINING_TEXT = 'The rig is set up for another training. Please wait for your therapist.';

/**
 * A subject-role user's own session (GET /me/training), asked again whenever the
 * gateway runs a recorded session this page does not know as theirs (the
 * therapist may have just scheduled it). Null for staff and while unknown.
 */
function useOwnSession(enabled: boolean, gatewaySession: string | null): { known: boolean; sessionId: string | null } {
  const [own, setOwn] = useState<{ known: boolean; sessionId: string | null; asked: string | null }>({ known: false, sessionId: null, asked: null });
  useEffect(() => {
    if (!enabled) return;
    if (own.known && (gatewaySession === null || gatewaySession === own.sessionId || gatewaySession === own.asked)) return;
    let cancelled = false;
    void call(readMyTraining()).then((result) => {
      if (cancelled) return;
      setOwn({ known: true, sessionId: result.ok ? result.data.session_id : null, asked: gatewaySession });
    });
    return () => {
      cancelled = true;
    };
  }, [enabled, gatewaySession, own]);
  return { known: own.known, sessionId: own.sessionId };
}

/** An inline protocol from `?spec=<json>` (demos, tests); else null. */
function specFromUrl(): Record<string, unknown> | null {
  const raw = new URLSearchParams(window.location.search).get('spec');
  if (!raw) return null;
  try {
    const value: unknown = JSON.parse(raw);
    return typeof value === 'object' && value !== null && !Array.isArray(value) ? (value as Record<string, unknown>) : null;
  } catch {
    return null;
  }
}

/**
 * /train: the subject's view. Large and calm: the live canvas, the step
 * (countdown, task, rest), the score after each task, progress, and a big stop
 * button (also Space / Escape). React renders only this slow chrome; the
 * canvas draws itself every animation frame.
 */
export function TrainingPage({ client: injected }: { client?: LiveClient }) {
  const client = useLiveClient(injected);
  const snap = useLiveSnapshot(client);
  const connected = snap.connection === 'open';
  const state = snap.state;
  const screen = screenFor(state, connected);
  const left = useCountdown(client, snap);
  const cue = activeTerminal(state?.direction);
  const isSim = snap.hello?.rig === 'sim';
  // The toggle shows the gateway's driver (state.driver), one for every tab;
  // A click shows at once and the state confirms it (live/status.ts).
  const [request, setRequest] = useState<DriverRequest | null>(null);
  const driver = shownDriver(state, request);
  // "Stop sent" answers the screen it was pressed on; it goes when that screen does.
  const [stopNote, setStopNote] = useState<TransientNote | null>(null);
  const stopSent = visibleNote(stopNote, screen);
  useEffect(() => {
    // Dropped, not just hidden: back on the same screen later (idle → fault →
    // reset → idle) the old note must not come back.
    if (stopNote !== null && stopNote.screen !== screen) setStopNote(null);
  }, [stopNote, screen]);
  const beeper = useMemo(() => new Beeper(), []);
  const [beeps, setBeeps] = useState(0);
  const rendererRef = useRef<LiveRenderer | null>(null);
  const canvasWrapRef = useRef<HTMLDivElement>(null);
  const inputRef = useRef<InputDriver | null>(null);
  const spec = useMemo(() => specFromUrl(), []);

  const estop = useCallback(
    (source: 'button' | 'keyboard' | 'gamepad') => {
      const ok = client.estop(source);
      const now = client.getSnapshot();
      setStopNote({
        text: ok ? 'Stop sent to the rig.' : 'Not connected to the rig: use the rig’s own stop switch.',
        screen: screenFor(now.state, now.connection === 'open'),
      });
    },
    [client, setStopNote],
  );

  // Beeps: unlock audio on the first gesture, play on `beep` events.
  useEffect(() => {
    const off = beeper.unlockOnFirstGesture();
    const offEvents = client.onEvent((e) => {
      if (e.event === 'beep') {
        beeper.beep(e.message === 'start' ? 'start' : e.message === 'end' ? 'end' : 'other');
        setBeeps(beeper.played);
      }
    });
    return () => {
      off();
      offEvents();
      beeper.close();
    };
  }, [beeper, client]);

  // Space and Escape stop the rig from anywhere on this page.
  useEffect(() => {
    const onKey = (e: KeyboardEvent) => {
      if (e.key === ' ' || e.key === 'Spacebar' || e.key === 'Escape') {
        e.preventDefault();
        if (e.type === 'keydown' && !e.repeat) estop('keyboard');
      }
    };
    window.addEventListener('keydown', onKey, true);
    window.addEventListener('keyup', onKey, true);
    return () => {
      window.removeEventListener('keydown', onKey, true);
      window.removeEventListener('keyup', onKey, true);
    };
  }, [estop]);

  // The gamepad's B / ○ button stops the rig too.
  useEffect(() => {
    const pad = new GamepadStop(() => estop('gamepad'));
    return () => pad.dispose();
  }, [estop]);

  // Interactive simulator: pointer / wheel / keys / gamepad → limb_input.
  const onRenderer = useCallback((r: LiveRenderer | null) => {
    rendererRef.current = r;
  }, []);
  useEffect(() => {
    const el = canvasWrapRef.current;
    if (!el) return;
    const drv = new InputDriver(client, el, {
      yToDegrees: (y) => rendererRef.current?.yToDegrees(y) ?? 0,
      currentAngle: () => client.ring.last(activeTerminal(client.getSnapshot().state?.direction) === 1 ? 'theta_1' : 'theta_2'),
    });
    inputRef.current = drv;
    return () => {
      drv.dispose();
      inputRef.current = null;
    };
  }, [client]);
  useEffect(() => {
    inputRef.current?.setEnabled(isSim && connected && driver === 'me');
  }, [isSim, connected, driver]);

  // A gateway without --interactive refuses limb_input: stop sending at once
  // (repeated errors would get this page disconnected) and say why.
  const [limbError, setLimbError] = useState<string | null>(null);
  useEffect(() => {
    if (snap.error?.command === 'limb_input') {
      setLimbError(snap.error.message);
      setRequest({ choice: 'virtual', t: client.getSnapshot().state?.t ?? 0 });
      inputRef.current?.setEnabled(false);
    }
  }, [snap.error, client]);
  const startError = snap.error?.command === 'start_protocol' ? snap.error.message : null;
  // The gateway only takes start/resume/reset from a therapist or admin
  // ticket (docs/websocket-protocol.md §4.5): a subject is told who starts.
  const user = useOptionalUser();
  const auth = useOptionalAuth();
  const isSubject = user !== null && user.role === 'subject';
  const mayStart = !isSubject;
  // Running, paused or held after a fault: never offer a demo inside a session.
  const running = protocolLoaded(state?.protocol);
  // The person training sees only their own recorded session: another person's
  // live run (trace, score) stays off their screen.
  const gatewaySession = running && state?.protocol.recorded ? (state.protocol.session_id ?? null) : null;
  const own = useOwnSession(isSubject, gatewaySession);
  const otherTraining = isSubject && gatewaySession !== null && (!own.known || own.sessionId !== gatewaySession);
  // A score given during another person's run stays hidden after it ends, too.
  const [foreignScore, setForeignScore] = useState<typeof snap.score>(null);
  useEffect(() => {
    if (otherTraining && snap.score) setForeignScore(snap.score);
  }, [otherTraining, snap.score]);
  const shownScore = otherTraining || snap.score === foreignScore ? null : snap.score;

  function chooseDriver(choice: DriverChoice) {
    setRequest({ choice, t: client.getSnapshot().state?.t ?? 0 });
  }

  function startDemo() {
    client.clearError();
    setStopNote(null);
    // An inline protocol from the page URL is honoured on the simulator only.
    if (spec && isSim) client.send({ type: 'start_protocol', spec });
    else client.send({ type: 'start_protocol', protocol: 'quick-demo' });
  }

  const progress = progressText(state?.protocol);
  const countdownN = wholeSeconds(left);

  return (
    <div className="training" data-screen={screen} data-beeps={beeps} data-driver={driver}>
      <header className="training__bar">
        <Link to="/" className="brand training__brand" aria-label="Duet home">
          Duet
        </Link>
        <p className="training__progress" data-testid="progress">
          {otherTraining ? 'Please wait' : progress ?? (connected ? 'Ready' : 'Connecting to the rig…')}
        </p>
        <p className="training__conn" data-testid="connection" data-state={snap.connection}>
          {linkStatusText(snap, { detail: false, rigName: isSim ? 'Simulator' : 'Rig connected' })}
        </p>
        {isSubject && user ? (
          <nav className="training__me" aria-label="Your account" data-testid="training-me">
            <span className="training__me-name" data-testid="current-user">{user.full_name || user.email}</span>
            <Link to="/account" className="button" data-testid="account-link">
              Account
            </Link>
            {auth ? (
              <button type="button" className="button" data-testid="logout" onClick={() => void auth.signOut()}>
                Sign out
              </button>
            ) : null}
          </nav>
        ) : user !== null ? (
          <Link to="/console" className="button training__back" data-testid="back-to-console">
            Back to console
          </Link>
        ) : null}
        <StopButton onStop={() => estop('button')} />
      </header>

      <ConnectionBanner link={snap} therapist={mayStart} />
      {/* The person training gets calm words; a therapist at this screen also the detail. */}
      <CalmStopNotice text={patientFaultText(snap.fault, connected ? state?.rig_state : undefined)} />
      {mayStart ? (
        <FaultBanner
          fault={snap.fault}
          faults={snap.faults}
          hint="Both handles are free. The therapist resets the rig from the console once both handles are at rest."
        />
      ) : null}
      {stopSent && !snap.fault ? (
        <p className="training__note" role="status">
          {stopSent}
        </p>
      ) : null}

      {otherTraining ? (
        <section className="training__other" data-testid="other-training">
          <p className="step__title" role="status">
            {OTHER_TRAINING_TEXT}
          </p>
        </section>
      ) : null}
      <div className="training__body" hidden={otherTraining}>
        <div className="training__canvas" ref={canvasWrapRef} data-interactive={driver === 'me' && isSim}>
          <LiveCanvas client={client} cueTerminal={cue} onRenderer={onRenderer} />
          <ul className="legend" aria-label="Legend">
            <li>
              <span className="legend__swatch legend__swatch--band" aria-hidden="true" /> Target band
            </li>
            <li>
              <span className="legend__swatch legend__swatch--t1" aria-hidden="true" /> Left handle
              {cue === 1 ? ' (you)' : ''}
            </li>
            <li>
              <span className="legend__swatch legend__swatch--t2" aria-hidden="true" /> Right handle
              {cue === 2 ? ' (you)' : ''}
            </li>
          </ul>
        </div>

        <aside className="training__side">
          {screen === 'countdown' ? (
            <section className="step step--countdown">
              <p className="step__title" role="status">
                Get ready
              </p>
              <p className="step__big" data-testid="countdown" data-seconds={countdownN ?? ''}>
                {countdownN ?? '…'}
              </p>
              {snap.notice ? <p className="step__hint">{snap.notice}</p> : null}
            </section>
          ) : null}
          {screen === 'task' || screen === 'practice' ? (
            <section className="step step--task" data-testid="task-running">
              <p className="step__title">{screen === 'practice' ? 'Practice run' : 'Follow the band'}</p>
              <p className="step__sub">{mmss(left)} left</p>
            </section>
          ) : null}
          {screen === 'rest' ? (
            <section className="step step--rest" data-testid="rest-screen">
              <p className="step__title" role="status">
                Rest
              </p>
              <p className="step__big" data-testid="rest-countdown">
                {mmss(left)}
              </p>
              <p className="step__hint">Relax your arms. The next task starts after the countdown.</p>
            </section>
          ) : null}
          {screen === 'paused' ? (
            <section className="step">
              <p className="step__title">Paused</p>
              <p className="step__hint">Your therapist will continue the session.</p>
            </section>
          ) : null}
          {screen === 'waiting' ? (
            <section className="step" data-testid="waiting-for-therapist">
              <p className="step__title" role="status">
                Waiting for your therapist to continue.
              </p>
              <p className="step__hint">Please rest your arms.</p>
            </section>
          ) : null}
          {screen === 'done' ? (
            <section className="step" data-testid="done">
              <p className="step__title">All done — thank you!</p>
            </section>
          ) : null}

          {shownScore ? <ScoreCard score={shownScore} /> : null}
          {shownScore ? <NextTaskNote last={snap.difficulty} scoreT={shownScore.t} /> : null}

          {connected && !running && !snap.fault && mayStart ? (
            <>
              <button type="button" className="button button--primary button--big" data-testid="start-demo" onClick={startDemo} aria-describedby="start-demo-note">
                Start quick demo
              </button>
              {/* Said before it starts: a demo has no subject, so no session keeps it. */}
              <p className="training__recording" id="start-demo-note" data-testid="not-recorded">
                Practice run: not recorded. To record a session, start it from the console with a subject.
              </p>
            </>
          ) : null}
          {running && state?.protocol.recorded === false ? (
            <p className="training__recording" data-testid="running-not-recorded">
              Practice run: not recorded.
            </p>
          ) : null}
          {connected && !running && !snap.fault && !mayStart ? (
            <p className="training__note" role="status" data-testid="wait-for-therapist">
              Your therapist starts the session from the console.
            </p>
          ) : null}
          {startError ? (
            <p className="alert alert--error" role="alert" data-testid="start-error">
              {startError}
            </p>
          ) : null}

          {isSim ? (
            <fieldset className="driver-toggle" data-testid="driver-toggle">
              <legend>Who moves the active limb?</legend>
              <label>
                <input type="radio" name="driver" value="virtual" checked={driver === 'virtual'} onChange={() => {
                    chooseDriver('virtual');
                    client.send({ type: 'set_driver', driver: 'virtual' });
                  }} data-testid="drive-virtual" />{' '}
                Virtual subject
              </label>
              <label>
                <input type="radio" name="driver" value="me" checked={driver === 'me'} onChange={() => {
                    client.clearError();
                    setLimbError(null);
                    chooseDriver('me');
                    client.send({ type: 'set_driver', driver: 'browser' });
                  }} data-testid="drive-me" />{' '}
                I&apos;ll drive
              </label>
              {driver === 'me' ? (
                <p className="driver-toggle__hint">Drag on the plot, use the mouse wheel, hold ↑ / ↓, or a gamepad stick.</p>
              ) : null}
              {limbError ? (
                <p className="alert alert--error" role="alert" data-testid="limb-error">
                  Driving is not available on this simulator: {limbError}
                </p>
              ) : null}
            </fieldset>
          ) : null}
        </aside>
      </div>
    </div>
  );
}


/**
 * Says plainly when the live link is down (words: live/link.ts): calm words
 * for the subject; for the therapist also what is wrong, e.g. which origin
 * the gateway refused.
 */
function ConnectionBanner({ link, therapist }: { link: LinkState; therapist: boolean }) {
  const [hadRig, setHadRig] = useState(false);
  useEffect(() => {
    if (link.connection === 'open') setHadRig(true);
  }, [link.connection]);
  const banner = linkBanner(link, { hadRig, therapist });
  if (banner === null) return null;
  return (
    <div className="alert alert--error" role="alert" data-testid="connection-banner" data-refused-origin={link.refusedOrigin ?? undefined}>
      {banner.text}
      {banner.detail ? <p className="alert__detail" data-testid="connection-detail">{banner.detail}</p> : null}
    </div>
  );
}
