import { describe, expect, it } from 'vitest';

import { fieldErrorsFor, toApiError } from './errors';

const FIELDS = ['code', 'height_cm', 'weight_kg', 'rom_left_min_deg'] as const;

describe('toApiError', () => {
  it('reads the project error envelope', () => {
    const error = toApiError(
      {
        error: {
          status: 422,
          code: 'validation_error',
          message: 'Some fields are invalid',
          fields: { height_cm: 'Input should be less than or equal to 250' },
        },
      },
      422,
    );
    expect(error).toEqual({
      status: 422,
      code: 'validation_error',
      message: 'Some fields are invalid',
      fields: { height_cm: 'Input should be less than or equal to 250' },
    });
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

  it("understands FastAPI's stock 422 detail list", () => {
    const error = toApiError(
      { detail: [{ loc: ['body', 'weight_kg'], msg: 'Input should be greater than or equal to 20', type: 'greater_than_equal' }] },
      422,
    );
    expect(error.fields).toEqual({ weight_kg: 'Input should be greater than or equal to 20' });
  });
});

describe('fieldErrorsFor', () => {
  it('puts each 422 message on its field and no form-level message', () => {
    const error = toApiError(
      {
        error: {
          status: 422,
          code: 'validation_error',
          message: 'Invalid input',
          fields: { height_cm: 'Input should be less than or equal to 250', weight_kg: 'Too light' },
        },
      },
      422,
    );
    expect(fieldErrorsFor(error, FIELDS)).toEqual({
      fields: { height_cm: 'Input should be less than or equal to 250', weight_kg: 'Too light' },
      formError: null,
    });
  });

  it('shows messages for unknown fields at form level so none is lost', () => {
    const error = toApiError(
      { error: { status: 422, code: 'validation_error', message: 'Invalid', fields: { rom_left: 'min must be less than max', height_cm: 'bad' } } },
      422,
    );
    expect(fieldErrorsFor(error, FIELDS)).toEqual({
      fields: { height_cm: 'bad' },
      formError: 'rom_left: min must be less than max',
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
