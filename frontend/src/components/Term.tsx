import { useId, useState } from 'react';
import { GLOSSARY, termLabel, type GlossaryEntry, type GlossaryId } from '../glossary';

/**
 * A label from the glossary ("Mean band error (θ̄)") with its explanation on
 * hover or keyboard focus. The explanation is a real element tied with
 * aria-describedby, so screen readers read it too; the glossary page
 * (/glossary) lists every entry with its source.
 */
export function Term({ id, withUnit = false }: { id: GlossaryId; withUnit?: boolean }) {
  const entry: GlossaryEntry = GLOSSARY[id];
  const tipId = useId();
  const [open, setOpen] = useState(false);
  return (
    <span
      className="term"
      onMouseEnter={() => setOpen(true)}
      onMouseLeave={() => setOpen(false)}
    >
      {/* eslint-disable-next-line jsx-a11y/no-static-element-interactions -- a tooltip's trigger: focus shows the explanation, Escape hides it (WAI-ARIA tooltip pattern); it is not a control */}
      <span
        className="term__label"
        // eslint-disable-next-line jsx-a11y/no-noninteractive-tabindex -- the trigger takes focus so keyboard users get the explanation
        tabIndex={0}
        aria-describedby={tipId}
        data-term={id}
        onFocus={() => setOpen(true)}
        onBlur={() => setOpen(false)}
        onKeyDown={(e) => {
          if (e.key === 'Escape') setOpen(false);
        }}
      >
        {termLabel(id, { withUnit })}
      </span>
      <span id={tipId} role="tooltip" className={open ? 'term__tip term__tip--open' : 'term__tip'}>
        {entry.explanation}
      </span>
    </span>
  );
}
