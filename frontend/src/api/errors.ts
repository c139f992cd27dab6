/**
 * Turning the backend's error bodies into something the UI can show.
 *
 * Every 4xx from the backend looks like
 *   {"error": {"status": 422, "code": "validation_error", "message": "…",
 *              "fields": {"height_cm": "Input should be less than or equal to 250"}}}
 * `fields` maps a flat field name to its message (present for 422).
 */

export type FieldErrors = Record<string, string>;

export interface ApiError {
  /** HTTP status, or 0 when the server could not be reached. */
  status: number;
  /** Machine code from the body ("validation_error", "conflict", …) or a local one. */
  code: string;
  /** Human summary, safe to show. */
  message: string;
  /** Per-field messages (flat field name → message); empty when none. */
  fields: FieldErrors;
}

const FALLBACK_MESSAGES: Record<number, string> = {
  0: 'Cannot reach the server. Check the connection and try again.',
  401: 'Your session has ended. Please sign in again.',
  403: 'You do not have permission to do that.',
  404: 'Not found.',
  409: 'This conflicts with an existing record.',
  422: 'Some fields need attention.',
  429: 'Too many requests. Please wait a moment and try again.',
};

function isRecord(value: unknown): value is Record<string, unknown> {
  return typeof value === 'object' && value !== null && !Array.isArray(value);
}

function stringFields(value: unknown): FieldErrors {
  const out: FieldErrors = {};
  if (!isRecord(value)) return out;
  for (const [name, message] of Object.entries(value)) {
    if (typeof message === 'string' && message !== '') out[name] = message;
    else if (Array.isArray(message) && typeof message[0] === 'string') out[name] = message[0];
  }
  return out;
}

/**
 * FastAPI's stock 422 body (`{"detail": [{"loc": ["body", "height_cm"], "msg": "…"}]}`),
 * in case a route ever answers without the project's error envelope.
 */
function fieldsFromFastApiDetail(detail: unknown): FieldErrors {
  const out: FieldErrors = {};
  if (!Array.isArray(detail)) return out;
  for (const item of detail) {
    if (!isRecord(item) || !Array.isArray(item.loc) || typeof item.msg !== 'string') continue;
    const loc = item.loc.filter((part): part is string => typeof part === 'string' && part !== 'body');
    const name = loc[loc.length - 1];
    if (name !== undefined && !(name in out)) out[name] = item.msg;
  }
  return out;
}

/**
 * Normalise whatever an API call returned as its error (a parsed JSON body, a text
 * body, or a thrown fetch error) plus the HTTP status into an {@link ApiError}.
 */
export function toApiError(body: unknown, status: number | undefined): ApiError {
  const httpStatus = status ?? 0;
  const fallback = FALLBACK_MESSAGES[httpStatus] ?? `Unexpected error (HTTP ${httpStatus}).`;

  if (isRecord(body) && isRecord(body.error)) {
    const err = body.error;
    return {
      status: typeof err.status === 'number' ? err.status : httpStatus,
      code: typeof err.code === 'string' ? err.code : `http_${httpStatus}`,
      message: typeof err.message === 'string' && err.message !== '' ? err.message : fallback,
      fields: stringFields(err.fields),
    };
  }
  if (isRecord(body) && 'detail' in body) {
    const fields = fieldsFromFastApiDetail(body.detail);
    return {
      status: httpStatus,
      code: httpStatus === 422 ? 'validation_error' : `http_${httpStatus}`,
      message: typeof body.detail === 'string' ? body.detail : fallback,
      fields,
    };
  }
  return {
    status: httpStatus,
    code: httpStatus === 0 ? 'network_error' : `http_${httpStatus}`,
    message: fallback,
    fields: {},
  };
}

/**
 * Split an error into messages shown next to known fields and the rest, shown once
 * above the form. A 409 (duplicate code) goes on the `code` field unless the body
 * names another field.
 */
export function fieldErrorsFor(
  error: ApiError,
  knownFields: readonly string[],
): { fields: FieldErrors; formError: string | null } {
  const known = new Set(knownFields);
  const fields: FieldErrors = {};
  const leftovers: string[] = [];

  for (const [name, message] of Object.entries(error.fields)) {
    if (known.has(name)) fields[name] = message;
    else leftovers.push(name === '' || name === '__root__' ? message : `${name}: ${message}`);
  }

  if (error.status === 409 && Object.keys(fields).length === 0 && known.has('code')) {
    fields.code = error.message;
    return { fields, formError: leftovers.length ? leftovers.join(' ') : null };
  }

  let formError: string | null = null;
  if (leftovers.length) formError = leftovers.join(' ');
  else if (Object.keys(fields).length === 0) formError = error.message;
  return { fields, formError };
}
