import type { ReactNode } from 'react';

interface FieldProps {
  /** API field name; gives the ids `field-<name>` and `error-<name>`. */
  name: string;
  label: string;
  hint?: string;
  error?: string;
  /** Renders the control with the id/aria wiring it must carry. */
  children: (control: {
    id: string;
    name: string;
    'data-testid': string;
    'aria-invalid': boolean;
    'aria-describedby': string | undefined;
  }) => ReactNode;
}

/** A labelled form control with an optional hint and an inline error under it. */
export function Field({ name, label, hint, error, children }: FieldProps) {
  const id = `field-${name}`;
  const hintId = hint ? `hint-${name}` : undefined;
  const errorId = error ? `error-${name}` : undefined;
  const describedBy = [errorId, hintId].filter(Boolean).join(' ') || undefined;

  return (
    <div className={error ? 'field field--invalid' : 'field'}>
      <div className="field__label-row">
        <label htmlFor={id}>{label}</label>
        {hint && (
          <span id={hintId} className="field__hint">
            {hint}
          </span>
        )}
      </div>
      {children({ id, name, 'data-testid': id, 'aria-invalid': Boolean(error), 'aria-describedby': describedBy })}
      {error && (
        <p id={errorId} className="field__error" data-testid={errorId}>
          {error}
        </p>
      )}
    </div>
  );
}
