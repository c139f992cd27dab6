import { useEffect, useRef, type ReactNode } from 'react';

interface Props {
  title: string;
  children: ReactNode;
  confirmLabel: string;
  onConfirm: () => void;
  onCancel: () => void;
  testId?: string;
  confirmTestId?: string;
}

/**
 * A small modal confirm step (keyboard: focus starts on Cancel, Tab cycles
 * inside, Escape cancels). Used before anything that moves a rig out of a
 * safe state.
 */
export function ConfirmDialog({ title, children, confirmLabel, onConfirm, onCancel, testId, confirmTestId }: Props) {
  const cancelRef = useRef<HTMLButtonElement>(null);
  const boxRef = useRef<HTMLDivElement>(null);
  useEffect(() => {
    const previous = document.activeElement as HTMLElement | null;
    cancelRef.current?.focus();
    return () => previous?.focus?.();
  }, []);

  function onKeyDown(e: React.KeyboardEvent) {
    if (e.key === 'Escape') {
      e.preventDefault();
      onCancel();
    } else if (e.key === 'Tab') {
      const buttons = boxRef.current?.querySelectorAll<HTMLElement>('button');
      if (!buttons || buttons.length === 0) return;
      const first = buttons[0] as HTMLElement;
      const last = buttons[buttons.length - 1] as HTMLElement;
      if (e.shiftKey && document.activeElement === first) {
        e.preventDefault();
        last.focus();
      } else if (!e.shiftKey && document.activeElement === last) {
        e.preventDefault();
        first.focus();
      }
    }
  }

  return (
    <div className="dialog-backdrop">
      {/* eslint-disable-next-line jsx-a11y/no-noninteractive-element-interactions -- a modal dialog keeps Tab among its own buttons (WAI-ARIA dialog pattern); the keys bubble up from them */}
      <div
        className="dialog"
        role="dialog"
        aria-modal="true"
        aria-labelledby="dialog-title"
        data-testid={testId}
        ref={boxRef}
        onKeyDown={onKeyDown}
      >
        <h2 id="dialog-title">{title}</h2>
        <div className="dialog__body">{children}</div>
        <div className="form-actions">
          <button type="button" className="button button--secondary" ref={cancelRef} onClick={onCancel} data-testid="dialog-cancel">
            Cancel
          </button>
          <button type="button" className="button button--primary" onClick={onConfirm} data-testid={confirmTestId}>
            {confirmLabel}
          </button>
        </div>
      </div>
    </div>
  );
}
