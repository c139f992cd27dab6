import type { FaultInfo } from '../live/protocol';
import { faultDetailLines } from '../live/status';

/**
 * For the therapist: the latched fault with its technical detail, and every
 * fault reported after it while it stayed latched (a lost link under a
 * watchdog fault, a second e-stop). Stays until a reset succeeds.
 */
export function FaultBanner({ fault, faults = [], hint }: { fault: FaultInfo | null; faults?: FaultInfo[]; hint?: string }) {
  if (!fault) return null;
  const later = faultDetailLines(faults.length ? faults : [fault]).slice(1);
  return (
    <div className="fault-banner" role="alert" data-testid="fault-banner" data-code={fault.code}>
      <strong className="fault-banner__title">Stopped: {fault.reason}</strong>
      {fault.detail ? <span className="fault-banner__detail"> ({fault.detail})</span> : null}
      {later.length ? (
        <ul className="fault-banner__later" data-testid="fault-later" aria-label="Reported since">
          {later.map((line, i) => (
            <li key={i}>{line}</li>
          ))}
        </ul>
      ) : null}
      {hint ? <p className="fault-banner__hint">{hint}</p> : null}
    </div>
  );
}

/** For the person training: calm plain words about a stop (see `patientFaultText`). */
export function CalmStopNotice({ text }: { text: string | null }) {
  if (!text) return null;
  return (
    <p className="calm-stop" role="status" data-testid="calm-stop">
      {text}
    </p>
  );
}
