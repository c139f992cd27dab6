import { fireEvent, render, screen, within } from '@testing-library/react';
import { useState } from 'react';
import { describe, expect, it } from 'vitest';

import { FMA_SECTIONS } from '../assessmentCatalogue.gen';
import { AshworthTableInput, FuglMeyerFieldset } from './FuglMeyerForm';
import {
  ashworthBody,
  ashworthFrom,
  fmaSummary,
  itemsBody,
  motorSubtotal,
  points,
  sectionSubtotal,
  signedPoints,
  subtotalText,
  type AshworthTable,
  type FmaScores,
} from './fuglMeyer';

const section = (key: string) => FMA_SECTIONS.find((s) => s.key === key)!;
const full = (...keys: string[]): FmaScores =>
  Object.fromEntries(keys.flatMap((k) => section(k).items.map((i) => [i.key, Math.max(...i.scores)])));

describe('Fugl-Meyer form logic', () => {
  it('takes the standard form from the generated catalogue', () => {
    expect(FMA_SECTIONS.map((s) => [s.key, s.maxPoints, s.items.length])).toEqual([
      ['A', 36, 18],
      ['B', 10, 5],
      ['C', 14, 7],
      ['D', 6, 3],
      ['H', 12, 6],
      ['JM', 24, 12],
      ['JP', 24, 12],
    ]);
  });

  it('adds up subtotals and counts the items not scored', () => {
    const scores: FmaScores = { ...full('A'), b_circumduction: 1, d_time: 0 };
    delete scores.a_normal_reflex_activity;
    const a = sectionSubtotal(section('A'), scores);
    expect([a.points, a.maxPoints, a.missing]).toEqual([34, 36, 1]);
    expect(subtotalText('A', a.points, a.maxPoints, a.missing)).toBe('A 34/36 — 1 item not scored');
    const motor = motorSubtotal(scores);
    expect([motor.points, motor.scored, motor.missing]).toEqual([35, 19, 14]);
    expect(subtotalText('A–D', 66, 66, 0)).toBe('A–D 66/66');
    expect(motorSubtotal(full('A', 'B', 'C', 'D')).points).toBe(66);
  });

  it('sends only the scored items, a 0 included', () => {
    expect(itemsBody({})).toBeNull();
    expect(itemsBody({ d_time: 0, c_mass_flexion: 2 })).toEqual({ c_mass_flexion: 2, d_time: 0 });
  });

  it('turns the Ashworth table into the body and back, 1+ intact', () => {
    const table: AshworthTable = { 'elbow flexors|left': '1+', 'wrist flexors|right': '3' };
    const kept = [{ muscle_group: 'biceps', side: null, grade: '2' as const }];
    const body = ashworthBody(table, kept);
    expect(body).toEqual([
      { muscle_group: 'elbow flexors', side: 'left', grade: '1+' },
      { muscle_group: 'wrist flexors', side: 'right', grade: '3' },
      { muscle_group: 'biceps', side: null, grade: '2' },
    ]);
    expect(ashworthFrom(body)).toEqual({ table, kept });
  });

  it('writes points as whole numbers, never 28.0', () => {
    expect(points(28)).toBe('28');
    expect(points(1.5)).toBe('1.5');
    expect(signedPoints(7)).toBe('+7');
    expect(signedPoints(-0.5)).toBe('−0.5');
    expect(points(null)).toBe('—');
    expect(fmaSummary({ fma_motor: null, fma_total: 28 })).toBe('A–D 28/66 (total only)');
  });
});

function Harness() {
  const [scores, setScores] = useState<FmaScores>({});
  const [table, setTable] = useState<AshworthTable>({});
  return (
    <>
      <FuglMeyerFieldset scores={scores} onChange={setScores} />
      <AshworthTableInput table={table} onChange={setTable} />
      <pre data-testid="state">{JSON.stringify({ items: itemsBody(scores), ashworth: ashworthBody(table) })}</pre>
    </>
  );
}

describe('Fugl-Meyer form', () => {
  it('scores items by their names and keeps a running, partial subtotal', () => {
    render(<Harness />);
    expect(screen.getByTestId('fma-subtotal-A').textContent).toBe('A 0/36 — 18 items not scored');
    const item = within(screen.getByRole('group', { name: 'Shoulder retraction' }));
    fireEvent.click(item.getByRole('radio', { name: '2' }));
    fireEvent.click(within(screen.getByRole('group', { name: 'Flexors: biceps and finger flexors' })).getByRole('radio', { name: '2' }));
    expect(screen.getByTestId('fma-subtotal-A').textContent).toBe('A 4/36 — 16 items not scored');
    expect(screen.getByTestId('fma-subtotal-total').textContent).toBe('A–D 4/66 — 31 items not scored');
    // Reflex items offer only 0 and 2.
    expect(within(screen.getByRole('group', { name: 'Extensors: triceps' })).queryByRole('radio', { name: '1' })).toBeNull();
    // Back to not scored.
    fireEvent.click(item.getByRole('radio', { name: 'not scored' }));
    expect(screen.getByTestId('fma-subtotal-A').textContent).toBe('A 2/36 — 17 items not scored');
    expect(JSON.parse(screen.getByTestId('state').textContent!).items).toEqual({ a_reflex_flexors: 2 });
  });

  it('grades Ashworth per muscle group and side', () => {
    render(<Harness />);
    fireEvent.change(screen.getByRole('combobox', { name: 'elbow flexors, left' }), { target: { value: '1+' } });
    expect(JSON.parse(screen.getByTestId('state').textContent!).ashworth).toEqual([{ muscle_group: 'elbow flexors', side: 'left', grade: '1+' }]);
    const options = within(screen.getByRole('combobox', { name: 'wrist flexors, right' })).getAllByRole('option');
    expect(options.map((o) => o.textContent)).toEqual(['not tested', '0', '1', '1+', '2', '3', '4']);
  });
});
