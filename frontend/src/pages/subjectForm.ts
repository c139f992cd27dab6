/**
 * The subject form's model: what the inputs hold (strings, as the DOM gives them)
 * and how that becomes a request body (numbers, or null for "not given").
 * No React here, so it can be unit-tested alone.
 */
import type { DominantHand, ImpairedSide, Sex, Subject, SubjectCreate } from '../api/client';
import { checkValue, sentenceFor } from '../api/errorsCatalog';

export const NUMBER_FIELDS = [
  'year_of_birth',
  'height_cm',
  'weight_kg',
  'rom_left_min_deg',
  'rom_left_max_deg',
  'rom_right_min_deg',
  'rom_right_max_deg',
] as const;
export const TEXT_FIELDS = ['diagnosis', 'group_label', 'notes'] as const;
export const CHOICE_FIELDS = ['sex', 'dominant_hand', 'impaired_side'] as const;

export type NumberField = (typeof NUMBER_FIELDS)[number];
export type TextField = (typeof TEXT_FIELDS)[number];
export type ChoiceField = (typeof CHOICE_FIELDS)[number];
export type FieldName = 'code' | NumberField | TextField | ChoiceField;

export const FIELD_NAMES: readonly FieldName[] = ['code', ...NUMBER_FIELDS, ...TEXT_FIELDS, ...CHOICE_FIELDS];

/** Every input's raw value; '' means empty. */
export type FormValues = Record<FieldName, string>;

/** The body sent on create (POST) and on edit (PATCH: the same, every field sent so blanks clear). */
export type SubjectPayload = SubjectCreate;

export const SEX_OPTIONS: ReadonlyArray<{ value: Sex; label: string }> = [
  { value: 'female', label: 'Female' },
  { value: 'male', label: 'Male' },
  { value: 'other', label: 'Other' },
  { value: 'undisclosed', label: 'Undisclosed' },
];
export const HAND_OPTIONS: ReadonlyArray<{ value: DominantHand; label: string }> = [
  { value: 'left', label: 'Left' },
  { value: 'right', label: 'Right' },
  { value: 'ambidextrous', label: 'Ambidextrous' },
];
export const SIDE_OPTIONS: ReadonlyArray<{ value: ImpairedSide; label: string }> = [
  { value: 'left', label: 'Left' },
  { value: 'right', label: 'Right' },
  { value: 'none', label: 'None' },
];

export function emptyFormValues(): FormValues {
  return Object.fromEntries(FIELD_NAMES.map((name) => [name, ''])) as FormValues;
}

/** Fill the form from a stored subject (null → ''). */
export function subjectToFormValues(subject: Subject): FormValues {
  const values = emptyFormValues();
  for (const name of FIELD_NAMES) {
    const value = subject[name];
    values[name] = value === null || value === undefined ? '' : String(value);
  }
  return values;
}

/**
 * Parse one number input. '' (or only spaces) → null. A comma is accepted as the
 * decimal mark. Anything else that is not a finite number → undefined (invalid).
 */
export function parseNumber(raw: string): number | null | undefined {
  const text = raw.trim().replace(',', '.');
  if (text === '') return null;
  const value = Number(text);
  return Number.isFinite(value) ? value : undefined;
}

/** Trimmed text, or null when empty. */
export function parseText(raw: string): string | null {
  const text = raw.trim();
  return text === '' ? null : text;
}

/**
 * Convert the form's strings into the request body, and check each value
 * against the field catalog (api/errorsCatalog.ts) in the same words the
 * server's 422 would use ("Height must be at most 250 cm"). What only the
 * server knows (the rig's limits, a code already taken) stays its to judge;
 * its 422 `fields` show inline the same way.
 */
export function formValuesToPayload(values: FormValues): { payload: SubjectPayload; errors: Record<string, string> } {
  const errors: Record<string, string> = {};
  const payload: SubjectPayload = { code: values.code.trim() };

  for (const name of ['code', ...NUMBER_FIELDS, ...TEXT_FIELDS] as const) {
    const problem = checkValue(name, values[name]);
    if (problem) errors[name] = problem;
  }
  for (const name of NUMBER_FIELDS) {
    const parsed = parseNumber(values[name]);
    if (parsed === undefined) errors[name] ??= sentenceFor(name, { kind: 'not_a_number' });
    else payload[name] = parsed;
  }
  for (const side of ['left', 'right'] as const) {
    const low = payload[`rom_${side}_min_deg`];
    const high = payload[`rom_${side}_max_deg`];
    const key = `rom_${side}_max_deg` as const;
    if (typeof low === 'number' && typeof high === 'number' && low >= high && !errors[key]) {
      const Side = side === 'left' ? 'Left' : 'Right';
      errors[key] = `${Side} maximum must be greater than the ${side} minimum (${low}°)`;
    }
  }
  for (const name of TEXT_FIELDS) payload[name] = parseText(values[name]);
  payload.sex = (parseText(values.sex) as Sex | null) ?? null;
  payload.dominant_hand = (parseText(values.dominant_hand) as DominantHand | null) ?? null;
  payload.impaired_side = (parseText(values.impaired_side) as ImpairedSide | null) ?? null;

  return { payload, errors };
}
