/**
 * One catalog of the fields people fill in (label, unit, limits), used both by
 * the forms' own checks (pages/subjectForm.ts) and to word the server's 422
 * issues (api/errors.ts), so a message reads the same whoever finds the
 * problem: "Height must be at most 250 cm", never "Input should be less than
 * or equal to 250" and never a regular expression.
 */

export interface FieldSpec {
  label: string;
  /** '°' is written without a space ("at most 180°"); others with one ("250 cm"). */
  unit?: string;
  min?: number;
  max?: number | (() => number);
  /** Whole numbers only. */
  integer?: boolean;
  /** Say "between min and max" for either bound (a year, a score), not "at least"/"at most". */
  between?: boolean;
  required?: boolean;
  maxLength?: number;
  /** Checked by the form; its words (`allowed`) are what people read. */
  pattern?: RegExp;
  allowed?: string;
  /** The values a choice field takes, in words. */
  choices?: readonly string[];
}

const CURRENT_YEAR = (): number => new Date().getFullYear();
const ANGLE = { unit: '°', min: -180, max: 180 } as const;

/** Field path (list indices as `*`) → its spec. Subject record and clinical assessment. */
export const FIELD_CATALOG: Record<string, FieldSpec> = {
  code: {
    label: 'Code',
    required: true,
    maxLength: 32,
    pattern: /^[A-Za-z0-9_-]+$/,
    allowed: "letters, digits, '-' and '_'",
  },
  year_of_birth: { label: 'Year of birth', min: 1900, max: CURRENT_YEAR, integer: true, between: true },
  sex: { label: 'Sex', choices: ['female', 'male', 'other', 'undisclosed'] },
  height_cm: { label: 'Height', unit: 'cm', min: 50, max: 250 },
  weight_kg: { label: 'Weight', unit: 'kg', min: 20, max: 300 },
  dominant_hand: { label: 'Dominant hand', choices: ['left', 'right', 'ambidextrous'] },
  impaired_side: { label: 'Impaired side', choices: ['left', 'right', 'none'] },
  diagnosis: { label: 'Diagnosis', maxLength: 2000 },
  group_label: { label: 'Group', maxLength: 64 },
  notes: { label: 'Notes', maxLength: 10000 },
  rom_left_min_deg: { label: 'Left minimum', ...ANGLE },
  rom_left_max_deg: { label: 'Left maximum', ...ANGLE },
  rom_right_min_deg: { label: 'Right minimum', ...ANGLE },
  rom_right_max_deg: { label: 'Right maximum', ...ANGLE },
  assessed_on: { label: 'Date of the assessment', required: true },
  timepoint: { label: 'Time point', maxLength: 32 },
  assessor: { label: 'Assessor', required: true, maxLength: 200 },
  fma_total: { label: 'Fugl-Meyer total', unit: 'points', min: 0, max: 66, integer: true, between: true },
  fma_items: { label: 'Fugl-Meyer item scores' },
  'ashworth.*.muscle_group': { label: 'Ashworth muscle group', required: true, maxLength: 100 },
  'ashworth.*.side': { label: 'Ashworth side', choices: ['left', 'right'] },
  'ashworth.*.grade': { label: 'Ashworth grade', choices: ['0', '1', '1+', '2', '3', '4'] },
  'measures.*.name': { label: 'Measure name', required: true, maxLength: 100 },
  'measures.*.value': { label: 'Measure value' },
  'measures.*.unit': { label: 'Measure unit', maxLength: 32 },
};

function catalogKey(field: string): string {
  return field
    .split('.')
    .map((part) => (/^\d+$/.test(part) ? '*' : part))
    .join('.');
}

const UNIT_SUFFIXES: ReadonlyArray<[string, string]> = [
  [' deg', '°'],
  [' cm', 'cm'],
  [' kg', 'kg'],
  [' ms', 'ms'],
  [' s', 's'],
];

/** The spec of a field path; an unknown field gets a label made from its last name ("page_size" → "Page size"). */
export function fieldSpec(field: string): FieldSpec {
  const known = FIELD_CATALOG[catalogKey(field)];
  if (known) return known;
  const names = field.split('.').filter((part) => part !== '' && !/^\d+$/.test(part));
  let words = (names[names.length - 1] ?? field).replace(/_/g, ' ').trim() || 'value';
  let unit: string | undefined;
  for (const [suffix, u] of UNIT_SUFFIXES) {
    if (words.endsWith(suffix)) {
      words = words.slice(0, -suffix.length);
      unit = u;
      break;
    }
  }
  if (words.endsWith(' id')) words = `${words.slice(0, -3)} ID`;
  return { label: words.charAt(0).toUpperCase() + words.slice(1), unit };
}

export function fieldLabel(field: string): string {
  return fieldSpec(field).label;
}

function maxOf(spec: FieldSpec): number | undefined {
  return typeof spec.max === 'function' ? spec.max() : spec.max;
}

/** A no-break space: "250 cm" never wraps between the number and its unit. */
export const NBSP = '\u00a0';

/** "250 cm", "180°", "1900". */
export function amount(value: number | string | undefined, unit?: string): string {
  const text = value === undefined ? '?' : String(value);
  if (!unit) return text;
  return unit === '°' ? `${text}°` : `${text}${NBSP}${unit}`;
}

function list(words: readonly string[]): string {
  if (words.length <= 1) return words.join('');
  return `${words.slice(0, -1).join(', ')} or ${words[words.length - 1]}`;
}

/** The kinds of problem a field can have (the server's pydantic types map onto these). */
export type Problem =
  | { kind: 'required' }
  | { kind: 'not_a_number' }
  | { kind: 'not_whole' }
  | { kind: 'too_small'; limit?: number; exclusive?: boolean }
  | { kind: 'too_large'; limit?: number; exclusive?: boolean }
  | { kind: 'too_long'; limit?: number }
  | { kind: 'too_short'; limit?: number }
  | { kind: 'pattern' }
  | { kind: 'choice' }
  | { kind: 'date' }
  | { kind: 'unknown_field' }
  | { kind: 'invalid' };

/** One sentence for a problem with a field, naming the field and its unit. */
export function sentenceFor(field: string, problem: Problem): string {
  const spec = fieldSpec(field);
  const { label, unit } = spec;
  const max = maxOf(spec);
  switch (problem.kind) {
    case 'required':
      return `${label} is required`;
    case 'not_a_number':
      return `${label} must be a number${unit ? ` (in ${unit === '°' ? 'degrees' : unit})` : ''}`;
    case 'not_whole':
      if (field === 'year_of_birth') return `${label} must be a whole year, for example 1968`;
      // A bounded count says its range too: "a whole number from 0 to 66 points".
      if (spec.between && spec.min !== undefined && max !== undefined) {
        return `${label} must be a whole number from ${amount(spec.min)} to ${amount(max, unit)}`;
      }
      return `${label} must be a whole number`;
    case 'too_small':
    case 'too_large': {
      if (spec.between && spec.min !== undefined && max !== undefined) {
        return `${label} must be between ${amount(spec.min)} and ${amount(max, unit)}`;
      }
      const limit = problem.limit ?? (problem.kind === 'too_small' ? spec.min : max);
      const word =
        problem.kind === 'too_small' ? (problem.exclusive ? 'more than' : 'at least') : problem.exclusive ? 'less than' : 'at most';
      return `${label} must be ${word} ${amount(limit, unit)}`;
    }
    case 'too_long': {
      const limit = problem.limit ?? spec.maxLength;
      return `${label} may have at most ${limit ?? 'a few'} characters`;
    }
    case 'too_short':
      return problem.limit !== undefined && problem.limit > 1 ? `${label} must have at least ${problem.limit} characters` : `${label} is required`;
    case 'pattern':
      if (spec.allowed) {
        return `${label} may use ${spec.allowed}${spec.maxLength ? ` (up to ${spec.maxLength} characters)` : ''}`;
      }
      return `${label} has characters that are not allowed`;
    case 'choice':
      return spec.choices ? `${label} must be one of ${list(spec.choices)}` : `${label} is not one of the choices`;
    case 'date':
      return `${label} must be a date, for example 2026-03-31`;
    case 'unknown_field':
      return `${label} is not a field Duet knows`;
    case 'invalid':
    default:
      return `${label} is not valid`;
  }
}

/** The server's issue kind (pydantic's type) and limits → a {@link Problem}; null when it is not one we word. */
export function problemFromServer(type: string, limits: Record<string, unknown> = {}): Problem | null {
  const num = (key: string): number | undefined => (typeof limits[key] === 'number' ? (limits[key] as number) : undefined);
  switch (type) {
    case 'missing':
      return { kind: 'required' };
    case 'extra_forbidden':
      return { kind: 'unknown_field' };
    case 'greater_than_equal':
      return { kind: 'too_small', limit: num('ge') };
    case 'greater_than':
      return { kind: 'too_small', limit: num('gt'), exclusive: true };
    case 'less_than_equal':
      return { kind: 'too_large', limit: num('le') };
    case 'less_than':
      return { kind: 'too_large', limit: num('lt'), exclusive: true };
    case 'string_too_long':
      return { kind: 'too_long', limit: num('max_length') };
    case 'string_too_short':
      return { kind: 'too_short', limit: num('min_length') };
    case 'string_pattern_mismatch':
      return { kind: 'pattern' };
    case 'int_parsing':
    case 'int_type':
    case 'int_from_float':
      return { kind: 'not_whole' };
    case 'float_parsing':
    case 'float_type':
    case 'finite_number':
      return { kind: 'not_a_number' };
    case 'literal_error':
    case 'enum':
      return { kind: 'choice' };
    default:
      if (type.startsWith('date')) return { kind: 'date' };
      return null;
  }
}

/**
 * Does a server message read like a framework's raw wording or carry a pattern?
 * Then it is not shown; the field's own sentence is.
 */
export function looksRaw(message: string): boolean {
  return (
    /\b(Input|String|List|Value|Dictionary|Object|Decimal) should\b/.test(message) ||
    /^(Field required|Extra inputs|Value error|JSON decode error)/.test(message) ||
    /\[\^?[A-Za-z0-9\\]+-/.test(message) || // a character class like [A-Za-z0-9_-]
    /\^.*\$/.test(message) || // an anchored pattern
    /\\[dws]/.test(message)
  );
}

/**
 * The form's own check of one value against the catalog (the same sentences the
 * server's issues become). `raw` is what the input holds; '' is "not given".
 * Returns the sentence, or null when the value is fine.
 */
export function checkValue(field: string, raw: string): string | null {
  const spec = fieldSpec(field);
  const text = raw.trim();
  if (text === '') return spec.required ? sentenceFor(field, { kind: 'required' }) : null;
  const isNumber = spec.min !== undefined || spec.max !== undefined || spec.integer;
  if (isNumber) {
    const value = Number(text.replace(',', '.'));
    if (!Number.isFinite(value)) return sentenceFor(field, { kind: 'not_a_number' });
    if (spec.integer && !Number.isInteger(value)) return sentenceFor(field, { kind: 'not_whole' });
    const max = maxOf(spec);
    if (spec.min !== undefined && value < spec.min) return sentenceFor(field, { kind: 'too_small' });
    if (max !== undefined && value > max) return sentenceFor(field, { kind: 'too_large' });
    return null;
  }
  if (spec.maxLength !== undefined && text.length > spec.maxLength) {
    // A code's length is part of what it may look like: one sentence says both.
    return sentenceFor(field, spec.pattern ? { kind: 'pattern' } : { kind: 'too_long' });
  }
  if (spec.pattern && !spec.pattern.test(text)) return sentenceFor(field, { kind: 'pattern' });
  if (spec.choices && !spec.choices.includes(text)) return sentenceFor(field, { kind: 'choice' });
  return null;
}
