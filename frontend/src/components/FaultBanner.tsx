import type { FaultInfo } from '../live/protocol';

/** A latched fault, stated plainly; stays until a reset succeeds. */
export function FaultBanner({ fault, hint }: { fault: FaultInfo | null; hint?: string }) {
  if (!fault) return null;
  return (
    <div className="fault-banner" role="alert" data-testid="fault-banner" data-code={fault.code}>
      <strong className="fault-banner__title">Stopped: {fault.reason}</strong>
      {fault.detail ? <span className="fault-banner__detail"> ({fault.detail})</span> : null}
      {hint ? <p className="fault-banner__hint">{hint}</p> : null}
    </div>
  );
}
