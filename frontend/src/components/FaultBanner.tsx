import type { ReactNode } from 'react';

import type { FaultInfo } from '../live/protocol';
import { faultDetailLines } from '../live/status';
import '../pages/console-fault.css';

/** A plain first sentence per fault code, before the technical detail (issue 13 item 6). */
const PLAIN: Record<string, string> = {
  estop: 'The emergency stop was pressed.',
  comms: 'The rig lost contact with this computer.',
  firmware: "The rig's controller stopped itself.",
  position: 'A handle went beyond its safe range.',
  current: 'A motor drew more current than is allowed.',
  acceleration: 'A handle sped up faster than is safe.',
  gap: 'The two handles drifted too far apart.',
  invalid_command: 'The rig was sent a command it could not carry out.',
};

export function plainFaultSentence(fault: FaultInfo): string {
  return `The rig stopped to keep the subject safe. ${PLAIN[fault.code] ?? 'A safety check tripped.'}`;
}

/**
 * The faults reported after the latched one, a run of the same one folded into
 * one line ("× 13, the last …"): a lost link reports itself every few ms.
 */
export function laterLines(faults: FaultInfo[]): string[] {
  const lines: string[] = [];
  const rest = faults.slice(1);
  for (let i = 0; i < rest.length; ) {
    const first = rest[i] as FaultInfo;
    let j = i + 1;
    while (j < rest.length && rest[j]?.code === first.code && rest[j]?.reason === first.reason) j++;
    const last = rest[j - 1] as FaultInfo;
    const [line] = faultDetailLines([first, last]).slice(1);
    lines.push(j - i === 1 ? (line ?? '') : (line ?? '').replace(`[${first.code}]`, `[${first.code}] × ${j - i}, the last`));
    i = j;
  }
  return lines;
}

/**
 * For the therapist: a plain first sentence, then the technical reason, code
 * and numbers (the fault's detail and time), and every fault reported after it
 * while it stayed latched (a lost link under a watchdog fault, a second
 * e-stop). Stays until a reset succeeds. `actions`: e.g. the reset button.
 */
export function FaultBanner({
  fault,
  faults = [],
  hint,
  actions,
}: {
  fault: FaultInfo | null;
  faults?: FaultInfo[];
  hint?: string;
  actions?: ReactNode;
}) {
  if (!fault) return null;
  const later = laterLines(faults.length ? faults : [fault]);
  return (
    <div className="fault-banner" role="alert" data-testid="fault-banner" data-code={fault.code}>
      <strong className="fault-banner__title" data-testid="fault-plain">
        {plainFaultSentence(fault)}
      </strong>
      <dl className="fault-banner__facts" data-testid="fault-detail">
        <div>
          <dt>Reason</dt>
          <dd>{fault.reason}</dd>
        </div>
        <div>
          <dt>Code</dt>
          <dd>
            <code>{fault.code}</code>
          </dd>
        </div>
        {fault.detail ? (
          <div>
            <dt>Detail</dt>
            <dd>{fault.detail}</dd>
          </div>
        ) : null}
        {Number.isFinite(fault.t) ? (
          <div>
            <dt>At</dt>
            <dd>t = {fault.t.toFixed(3)} s</dd>
          </div>
        ) : null}
      </dl>
      {later.length ? (
        <ul className="fault-banner__later" data-testid="fault-later" aria-label="Reported since">
          {later.map((line, i) => (
            <li key={i}>{line}</li>
          ))}
        </ul>
      ) : null}
      {hint ? <p className="fault-banner__hint">{hint}</p> : null}
      {actions ? <div className="fault-banner__actions">{actions}</div> : null}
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
