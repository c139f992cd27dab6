import { ASHWORTH_GRADES, ASHWORTH_MUSCLE_GROUPS, ASHWORTH_SIDES, FMA_SECTIONS, type FmaSectionEntry } from '../assessmentCatalogue.gen';
import { cellKey, motorSubtotal, sectionSubtotal, subtotalText, type AshworthGrade, type AshworthTable, type FmaScores } from './fuglMeyer';

function groupsOf(section: FmaSectionEntry) {
  const out: { group: string; items: FmaSectionEntry['items'] }[] = [];
  for (const item of section.items) {
    const last = out[out.length - 1];
    if (last && last.group === item.group) last.items.push(item);
    else out.push({ group: item.group, items: [item] });
  }
  return out;
}

function Section({ section, scores, onChange }: { section: FmaSectionEntry; scores: FmaScores; onChange: (key: string, score: number | undefined) => void }) {
  const sub = sectionSubtotal(section, scores);
  return (
    <fieldset className="fma-section" data-testid={`fma-section-${section.key}`}>
      <legend>
        {section.label}{' '}
        <output className="fma-subtotal" data-testid={`fma-subtotal-${section.key}`} data-partial={sub.missing > 0 && sub.scored > 0 ? 'true' : 'false'}>
          {subtotalText(section.key === 'JM' || section.key === 'JP' ? 'J' : section.key, sub.points, sub.maxPoints, sub.missing)}
        </output>
      </legend>
      {groupsOf(section).map(({ group, items }) => (
        <div key={group || section.key} className="fma-group">
          {group && <p className="fma-group__heading">{group}</p>}
          {items.map((item) => {
            const current = scores[item.key];
            return (
              <fieldset key={item.key} className="fma-item" data-testid={`fma-item-${item.key}`}>
                <legend className="fma-item__name">{item.name}</legend>
                <span className="fma-item__choices">
                  <label title="not scored">
                    <input type="radio" name={`fma-${item.key}`} aria-label="not scored" checked={current === undefined} onChange={() => onChange(item.key, undefined)} />—
                  </label>
                  {item.scores.map((score) => (
                    <label key={score}>
                      <input type="radio" name={`fma-${item.key}`} value={score} data-testid={`fma-${item.key}-${score}`} checked={current === score} onChange={() => onChange(item.key, score)} />
                      {score}
                    </label>
                  ))}
                </span>
              </fieldset>
            );
          })}
        </div>
      ))}
    </fieldset>
  );
}

/**
 * The Fugl-Meyer UE form, item by item (A–D, then the optional H and J behind a disclosure),
 * with a running subtotal per section and for A–D; "—" means not scored, so a partial form
 * says how many items are missing.
 */
export function FuglMeyerFieldset({ scores, onChange }: { scores: FmaScores; onChange: (next: FmaScores) => void }) {
  const set = (key: string, score: number | undefined) => {
    const next = { ...scores };
    if (score === undefined) delete next[key];
    else next[key] = score;
    onChange(next);
  };
  const motor = motorSubtotal(scores);
  const optional = FMA_SECTIONS.filter((s) => !s.motor);
  const optionalScored = optional.some((s) => sectionSubtotal(s, scores).scored > 0);
  return (
    <fieldset className="fma" data-testid="fma-form">
      <legend>Fugl-Meyer upper extremity, item by item</legend>
      <p className="muted">
        Score each item 0, 1 or 2 (reflex items 0 or 2); leave “—” for an item not scored. The totals are computed from the items.
      </p>
      <p className="fma-total">
        <output data-testid="fma-subtotal-total">{subtotalText('A–D', motor.points, motor.maxPoints, motor.missing)}</output>
      </p>
      {FMA_SECTIONS.filter((s) => s.motor).map((s) => (
        <Section key={s.key} section={s} scores={scores} onChange={set} />
      ))}
      <details className="fma-optional" open={optionalScored || undefined}>
        <summary>Optional: H. Sensation, J. Passive joint motion and joint pain</summary>
        {optional.map((s) => (
          <Section key={s.key} section={s} scores={scores} onChange={set} />
        ))}
      </details>
    </fieldset>
  );
}

/** Modified Ashworth per muscle group and side; a cell left at "not tested" is not sent. */
export function AshworthTableInput({ table, onChange }: { table: AshworthTable; onChange: (next: AshworthTable) => void }) {
  return (
    <table className="table table--compact ashworth-table" data-testid="ashworth-table">
      <caption className="subject-caption">Modified Ashworth (grades 0, 1, 1+, 2, 3, 4)</caption>
      <thead>
        <tr>
          <th scope="col">Muscle group</th>
          {ASHWORTH_SIDES.map((side) => (
            <th scope="col" key={side}>
              {side === 'left' ? 'Left' : 'Right'}
            </th>
          ))}
        </tr>
      </thead>
      <tbody>
        {ASHWORTH_MUSCLE_GROUPS.map((group) => (
          <tr key={group}>
            <th scope="row">{group}</th>
            {ASHWORTH_SIDES.map((side) => {
              const key = cellKey(group, side);
              return (
                <td key={side}>
                  <select
                    aria-label={`${group}, ${side}`}
                    data-testid={`ashworth-${group}-${side}`}
                    value={table[key] ?? ''}
                    onChange={(e) => {
                      const next = { ...table };
                      if (e.target.value === '') delete next[key];
                      else next[key] = e.target.value as AshworthGrade;
                      onChange(next);
                    }}
                  >
                    <option value="">not tested</option>
                    {ASHWORTH_GRADES.map((g) => (
                      <option key={g} value={g}>
                        {g}
                      </option>
                    ))}
                  </select>
                </td>
              );
            })}
          </tr>
        ))}
      </tbody>
    </table>
  );
}
