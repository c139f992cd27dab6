import { describe, expect, it } from 'vitest';

import type { Subject } from '../api/client';
import { emptyFormValues, formValuesToPayload, parseNumber, subjectToFormValues } from './subjectForm';

describe('parseNumber', () => {
  it.each([
    ['', null],
    ['   ', null],
    ['172', 172],
    [' 72.5 ', 72.5],
    ['72,5', 72.5],
    ['-15', -15],
    ['0', 0],
  ])('%j → %j', (raw, expected) => {
    expect(parseNumber(raw)).toBe(expected);
  });

  it('marks non-numbers invalid', () => {
    expect(parseNumber('abc')).toBeUndefined();
    expect(parseNumber('1e999')).toBeUndefined();
  });
});

describe('formValuesToPayload', () => {
  it('turns every empty input into null and keeps the code', () => {
    const values = { ...emptyFormValues(), code: '  S-001 ' };
    const { payload, errors } = formValuesToPayload(values);
    expect(errors).toEqual({});
    expect(payload).toEqual({
      code: 'S-001',
      year_of_birth: null,
      sex: null,
      height_cm: null,
      weight_kg: null,
      dominant_hand: null,
      impaired_side: null,
      diagnosis: null,
      group_label: null,
      notes: null,
      rom_left_min_deg: null,
      rom_left_max_deg: null,
      rom_right_min_deg: null,
      rom_right_max_deg: null,
    });
  });

  it('converts number inputs to numbers and trims text', () => {
    const values = {
      ...emptyFormValues(),
      code: 'S-002',
      year_of_birth: '1968',
      height_cm: '172.5',
      weight_kg: '80',
      rom_left_min_deg: '-30',
      rom_left_max_deg: '95',
      group_label: ' stroke-A ',
      sex: 'female',
      impaired_side: 'left',
      notes: '   ',
    };
    const { payload, errors } = formValuesToPayload(values);
    expect(errors).toEqual({});
    expect(payload).toMatchObject({
      code: 'S-002',
      year_of_birth: 1968,
      height_cm: 172.5,
      weight_kg: 80,
      rom_left_min_deg: -30,
      rom_left_max_deg: 95,
      rom_right_min_deg: null,
      group_label: 'stroke-A',
      sex: 'female',
      impaired_side: 'left',
      dominant_hand: null,
      notes: null,
    });
    expect(typeof payload.height_cm).toBe('number');
  });

  it('checks every value against the field catalog, in words naming the field and unit', () => {
    const year = new Date().getFullYear();
    const values = {
      ...emptyFormValues(),
      code: 'S 003',
      height_cm: '999',
      weight_kg: 'heavy',
      year_of_birth: '1968.5',
      rom_right_min_deg: '90',
      rom_right_max_deg: '10',
    };
    const { errors } = formValuesToPayload(values);
    expect(errors).toEqual({
      code: "Code may use letters, digits, '-' and '_' (up to 32 characters)",
      height_cm: 'Height must be at most 250\u00a0cm',
      weight_kg: 'Weight must be a number (in kg)',
      year_of_birth: 'Year of birth must be a whole year, for example 1968',
      rom_right_max_deg: 'Right maximum must be greater than the right minimum (90°)',
    });
    expect(formValuesToPayload({ ...emptyFormValues(), code: 'A', year_of_birth: String(year + 1) }).errors).toEqual({
      year_of_birth: `Year of birth must be between 1900 and ${year}`,
    });
    expect(formValuesToPayload({ ...emptyFormValues(), code: '' }).errors).toEqual({ code: 'Code is required' });
    for (const message of Object.values(errors)) expect(message).not.toMatch(/\^|\$|\[A-Z|Input should/);
  });

  it('round-trips a stored subject', () => {
    const subject: Subject = {
      id: 7,
      code: 'S-007',
      year_of_birth: 1950,
      sex: 'male',
      height_cm: 180,
      weight_kg: null,
      dominant_hand: 'right',
      impaired_side: 'none',
      diagnosis: null,
      group_label: 'control',
      notes: null,
      rom_left_min_deg: -10,
      rom_left_max_deg: 100,
      rom_right_min_deg: null,
      rom_right_max_deg: null,
      archived_at: null,
      created_at: '2026-01-01T00:00:00Z',
      updated_at: '2026-01-01T00:00:00Z',
    };
    const values = subjectToFormValues(subject);
    expect(values.height_cm).toBe('180');
    expect(values.weight_kg).toBe('');
    const { payload } = formValuesToPayload(values);
    expect(payload).toMatchObject({ code: 'S-007', height_cm: 180, weight_kg: null, sex: 'male', rom_left_min_deg: -10 });
  });
});
