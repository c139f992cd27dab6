import { describe, expect, it } from 'vitest';

import { fieldErrorsFor, humaneFieldMessage, toApiError } from './errors';
import { checkValue, fieldLabel, problemFromServer, sentenceFor, type Problem } from './errorsCatalog';

const FIELDS = ['code', 'height_cm', 'weight_kg', 'rom_left_min_deg', 'rom_left_max_deg'] as const;
const YEAR = new Date().getFullYear();
/** What must never reach a person: the framework's words or a pattern. */
const RAW = /Input should|String should|Field required|Value error|\^|\$|\[A-Z|\\d/;

describe('toApiError', () => {
  it('reads the project error envelope, wording each issue from the catalog', () => {
    const error = toApiError(
      {
        error: {
          status: 422,
          code: 'validation_error',
          message: 'Please check: Height must be at most 250\u00a0cm',
          fields: { height_cm: 'Input should be less than or equal to 250' },
          issues: [{ field: 'height_cm', type: 'less_than_equal', limits: { le: 250 } }],
        },
      },
      422,
    );
    expect(error).toEqual({
      status: 422,
      code: 'validation_error',
      message: 'Please check: Height must be at most 250\u00a0cm',
      fields: { height_cm: 'Height must be at most 250\u00a0cm' },
    });
  });

  it('never shows the raw wording, even from a server without issues', () => {
    const error = toApiError(
      {
        error: {
          status: 422,
          code: 'validation_error',
          message: 'Invalid request — code: String should match pattern ^[A-Za-z0-9_-]+$',
          fields: { code: "String should match pattern '^[A-Za-z0-9_-]+$'", shoe_size: 'Input should be a valid integer' },
        },
      },
      422,
    );
    expect(error.message).toBe('Some fields need attention.');
    expect(error.fields).toEqual({ code: 'Code is not valid', shoe_size: 'Shoe size is not valid' });
  });

  it('turns a pattern issue into the allowed characters, never the pattern', () => {
    const error = toApiError(
      { error: { status: 422, code: 'validation_error', message: 'x', fields: { code: 'Code may use …' }, issues: [{ field: 'code', type: 'string_pattern_mismatch', limits: {} }] } },
      422,
    );
    expect(error.fields.code).toBe("Code may use letters, digits, '-' and '_' (up to 32 characters)");
    expect(error.fields.code).not.toMatch(RAW);
  });

  it('names the field in front of a fragment and keeps a sentence as it is', () => {
    expect(humaneFieldMessage('rom_left_max_deg', '180° lies outside what the rig can do [-30, 150]°')).toBe(
      'Left maximum: 180° lies outside what the rig can do [-30, 150]°',
    );
    expect(humaneFieldMessage('code', 'the code S001 is already in use')).toBe('The code S001 is already in use');
    expect(humaneFieldMessage('rom_right_max_deg', 'Right maximum must be greater than the right minimum (90°)')).toBe(
      'Right maximum must be greater than the right minimum (90°)',
    );
    expect(humaneFieldMessage('body', 'record at least one of fma_total, ashworth, measures or a ROM')).toMatch(/^Record at least/);
  });

  it('tolerates a missing or null fields map', () => {
    expect(toApiError({ error: { status: 409, code: 'conflict', message: 'Code already in use' } }, 409).fields).toEqual({});
    expect(toApiError({ error: { status: 404, code: 'not_found', message: 'x', fields: null } }, 404).fields).toEqual({});
  });

  it('falls back to a readable message for bodies without the envelope', () => {
    const error = toApiError('Internal Server Error', 500);
    expect(error.status).toBe(500);
    expect(error.message).toMatch(/HTTP 500/);
    expect(error.fields).toEqual({});
  });

  it('treats a thrown fetch error as unreachable server', () => {
    const error = toApiError(new TypeError('Failed to fetch'), 0);
    expect(error.code).toBe('network_error');
    expect(error.message).toMatch(/Cannot reach the server/);
  });

  it("words FastAPI's stock 422 detail list from loc and ctx", () => {
    const error = toApiError(
      { detail: [{ loc: ['body', 'weight_kg'], msg: 'Input should be greater than or equal to 20', type: 'greater_than_equal', ctx: { ge: 20 } }] },
      422,
    );
    expect(error.fields).toEqual({ weight_kg: 'Weight must be at least 20\u00a0kg' });
  });
});

describe('the field catalog: each kind of constraint → one sentence', () => {
  const cases: Array<[string, Problem, string]> = [
    ['height_cm', { kind: 'too_large', limit: 250 }, 'Height must be at most 250\u00a0cm'],
    ['height_cm', { kind: 'too_small', limit: 50 }, 'Height must be at least 50\u00a0cm'],
    ['rom_left_min_deg', { kind: 'too_small', limit: -180 }, 'Left minimum must be at least -180°'],
    ['weight_kg', { kind: 'too_large', limit: 300, exclusive: true }, 'Weight must be less than 300\u00a0kg'],
    ['year_of_birth', { kind: 'too_small', limit: 1900 }, `Year of birth must be between 1900 and ${YEAR}`],
    ['year_of_birth', { kind: 'too_large' }, `Year of birth must be between 1900 and ${YEAR}`],
    ['year_of_birth', { kind: 'not_whole' }, 'Year of birth must be a whole year, for example 1968'],
    ['fma_total', { kind: 'too_large', limit: 66 }, 'Fugl-Meyer total must be between 0 and 66\u00a0points'],
    ['fma_total', { kind: 'not_whole' }, 'Fugl-Meyer total must be a whole number from 0 to 66\u00a0points'],
    ['height_cm', { kind: 'not_a_number' }, 'Height must be a number (in cm)'],
    ['code', { kind: 'pattern' }, "Code may use letters, digits, '-' and '_' (up to 32 characters)"],
    ['code', { kind: 'required' }, 'Code is required'],
    ['notes', { kind: 'too_long', limit: 10000 }, 'Notes may have at most 10000 characters'],
    ['impaired_side', { kind: 'choice' }, 'Impaired side must be one of left, right or none'],
    ['ashworth.2.grade', { kind: 'choice' }, 'Ashworth grade must be one of 0, 1, 1+, 2, 3 or 4'],
    ['assessed_on', { kind: 'date' }, 'Date of the assessment must be a date, for example 2026-03-31'],
    ['shoe_size', { kind: 'unknown_field' }, 'Shoe size is not a field Duet knows'],
    ['page_size', { kind: 'invalid' }, 'Page size is not valid'],
  ];
  it.each(cases)('%s %o', (field, problem, expected) => {
    expect(sentenceFor(field, problem)).toBe(expected);
    expect(sentenceFor(field, problem)).not.toMatch(RAW);
  });

  it('maps every server kind it knows, and says so when it does not', () => {
    expect(problemFromServer('less_than_equal', { le: 250 })).toEqual({ kind: 'too_large', limit: 250 });
    expect(problemFromServer('string_pattern_mismatch', { pattern: '^[A-Z]+$' })).toEqual({ kind: 'pattern' });
    expect(problemFromServer('int_from_float')).toEqual({ kind: 'not_whole' });
    expect(problemFromServer('date_from_datetime_parsing')).toEqual({ kind: 'date' });
    expect(problemFromServer('something_new')).toBeNull();
  });

  it('labels unknown fields from their name, with the unit from the suffix', () => {
    expect(fieldLabel('position_limits.theta_1_max_deg')).toBe('Theta 1 max');
    expect(fieldLabel('subject_id')).toBe('Subject ID');
    expect(sentenceFor('position_limits.theta_1_max_deg', { kind: 'too_large', limit: 150 })).toBe('Theta 1 max must be at most 150°');
  });

  it('checks a value the way the server does, in the same words', () => {
    expect(checkValue('height_cm', '300')).toBe('Height must be at most 250\u00a0cm');
    expect(checkValue('height_cm', '170,5')).toBeNull();
    expect(checkValue('height_cm', 'tall')).toBe('Height must be a number (in cm)');
    expect(checkValue('year_of_birth', '1899')).toBe(`Year of birth must be between 1900 and ${YEAR}`);
    expect(checkValue('year_of_birth', String(YEAR + 1))).toBe(`Year of birth must be between 1900 and ${YEAR}`);
    expect(checkValue('code', 'has space')).toBe("Code may use letters, digits, '-' and '_' (up to 32 characters)");
    expect(checkValue('code', 'X'.repeat(33))).toBe("Code may use letters, digits, '-' and '_' (up to 32 characters)");
    expect(checkValue('code', '')).toBe('Code is required');
    expect(checkValue('notes', '')).toBeNull();
    expect(checkValue('group_label', 'g'.repeat(65))).toBe('Group may have at most 64 characters');
  });
});

describe('fieldErrorsFor', () => {
  it('puts each 422 message on its field and no form-level message', () => {
    const error = toApiError(
      {
        error: {
          status: 422,
          code: 'validation_error',
          message: 'Please check',
          fields: { height_cm: 'Height must be at most 250\u00a0cm', weight_kg: 'Weight must be at least 20\u00a0kg' },
        },
      },
      422,
    );
    expect(fieldErrorsFor(error, FIELDS)).toEqual({
      fields: { height_cm: 'Height must be at most 250\u00a0cm', weight_kg: 'Weight must be at least 20\u00a0kg' },
      formError: null,
    });
  });

  it('shows messages for unknown fields at form level, in words, so none is lost', () => {
    const error = toApiError(
      { error: { status: 422, code: 'validation_error', message: 'Invalid', fields: { rom_left: 'min must be less than max', height_cm: 'Height must be a number' } } },
      422,
    );
    expect(fieldErrorsFor(error, FIELDS)).toEqual({
      fields: { height_cm: 'Height must be a number' },
      formError: 'Rom left: min must be less than max.',
    });
  });

  it('puts a 409 duplicate-code message on the code field', () => {
    const error = toApiError({ error: { status: 409, code: 'conflict', message: 'A subject with code S-001 already exists' } }, 409);
    expect(fieldErrorsFor(error, FIELDS)).toEqual({
      fields: { code: 'A subject with code S-001 already exists' },
      formError: null,
    });
  });

  it('uses the summary when there is nothing per field', () => {
    const error = toApiError({ error: { status: 403, code: 'forbidden', message: 'Therapists only' } }, 403);
    expect(fieldErrorsFor(error, FIELDS)).toEqual({ fields: {}, formError: 'Therapists only' });
  });
});
