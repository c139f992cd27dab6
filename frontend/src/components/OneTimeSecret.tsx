import { useState, type ReactNode } from 'react';

import './OneTimeSecret.css';

interface Props {
  /** The secret: shown once, selectable, with a copy button. */
  secret: string;
  /** What it is and for whom, e.g. "One-time password for <strong>a@b</strong>:". */
  title: ReactNode;
  /** What to do with it; the box always says it will not be shown again. */
  hint: ReactNode;
  onDone: () => void;
  /** data-testid of the box; its parts are `${partsTestId}-value`, `-copy` and `-done`. */
  testId: string;
  partsTestId: string;
}

/**
 * A secret the server hands out once (a user's one-time password, a rig's new
 * token): it is never stored in readable form, so this box is the only place it
 * can be read or copied before "Done" throws it away.
 */
export function OneTimeSecret({ secret, title, hint, onDone, testId, partsTestId }: Props) {
  const [copied, setCopied] = useState(false);
  async function copy() {
    try {
      await navigator.clipboard.writeText(secret);
      setCopied(true);
    } catch {
      setCopied(false);
    }
  }
  return (
    <div className="alert one-time" role="status" data-testid={testId}>
      <p>{title}</p>
      <p className="one-time__row">
        <code data-testid={`${partsTestId}-value`}>{secret}</code>
        <button type="button" className="button" onClick={() => void copy()} data-testid={`${partsTestId}-copy`}>
          {copied ? 'Copied' : 'Copy'}
        </button>
      </p>
      <p className="field__hint">It will not be shown again. {hint}</p>
      <button type="button" className="button button--secondary" onClick={onDone} data-testid={`${partsTestId}-done`}>
        Done
      </button>
    </div>
  );
}
