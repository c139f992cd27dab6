interface Props {
  onStop: () => void;
  disabled?: boolean;
  label?: string;
}

/** The large, always-visible e-stop. */
export function StopButton({ onStop, disabled, label = 'STOP' }: Props) {
  return (
    <button
      type="button"
      className="stop-button"
      data-testid="stop-button"
      onClick={onStop}
      disabled={disabled}
      aria-keyshortcuts="Space Escape"
      title="Stop the rig now (Space or Escape)"
    >
      <span className="stop-button__icon" aria-hidden="true">
        ■
      </span>
      {label}
    </button>
  );
}
