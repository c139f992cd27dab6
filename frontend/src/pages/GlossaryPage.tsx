import { useEffect } from 'react';
import { useLocation } from 'react-router';

import { GLOSSARY, termLabel, type GlossaryEntry, type GlossaryId } from '../glossary';

/** /glossary — every label Duet shows, in words, with the paper it comes from. */
export function GlossaryPage() {
  const { hash } = useLocation();

  // A link such as /glossary#theta_bar_deg scrolls to and focuses that entry.
  useEffect(() => {
    const id = decodeURIComponent(hash.replace(/^#/, ''));
    if (!id) return;
    const target = document.getElementById(id);
    target?.scrollIntoView({ block: 'start' });
    target?.focus();
  }, [hash]);

  const ids = Object.keys(GLOSSARY) as GlossaryId[];
  return (
    <section aria-labelledby="glossary-heading" className="glossary">
      <h1 id="glossary-heading">Glossary</h1>
      <p className="muted">What the measures on the dashboards and reports mean, and where each is defined.</p>
      <dl data-testid="glossary">
        {ids.map((id) => {
          const entry: GlossaryEntry = GLOSSARY[id];
          return (
            <div key={id} className="glossary__entry">
              <dt id={id} tabIndex={-1}>
                {termLabel(id)}
                {entry.unit ? <span className="muted">, {entry.unit}</span> : null}
              </dt>
              <dd>
                {entry.explanation}
                {entry.source ? <span className="glossary__source"> Source: {entry.source}.</span> : null}
              </dd>
            </div>
          );
        })}
      </dl>
    </section>
  );
}
