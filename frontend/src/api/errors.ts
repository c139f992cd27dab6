/**
 * Turning the backend's error bodies into something the UI can show.
 *
 * Every 4xx from the backend looks like
 *   {"error": {"status": 422, "code": "validation_error", "message": "…",
 *              "fields": {"height_cm": "Input should be less than or equal to 250"}}}
 * `fields` maps a flat field name to its message (present for 422), and a 422 from
 * request validation also lists `issues`: [{field, type, limits}] (pydantic's kind
 * and the limits, never its pattern). The messages people read come from one
 * catalog (./errorsCatalog): "Height must be at most 250 cm", not the server's raw
 * wording nor a regular expression; an unknown field reads "<Label> is not valid".
 */
import { fieldLabel, looksRaw, problemFromServer, sentenceFor } from './errorsCatalog';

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

const WHOLE_REQUEST = new Set(['', '__root__', 'body']);

/**
 * A field message the server wrote, fit to show: raw framework wording or a
 * pattern becomes "<Label> is not valid"; a fragment ("180° lies outside what the
 * rig can do") gets the field's label in front; a sentence stays as it is.
 */
export function humaneFieldMessage(field: string, message: string): string {
  if (looksRaw(message)) return sentenceFor(field, { kind: 'invalid' });
  const first = message.charAt(0);
  if (first === '' || first !== first.toLowerCase() || !/[a-z0-9-]/.test(first)) return message;
  if (WHOLE_REQUEST.has(field)) return first.toUpperCase() + message.slice(1);
  const label = fieldLabel(field);
  if (message.toLowerCase().includes(label.toLowerCase())) return first.toUpperCase() + message.slice(1);
  return `${label}: ${message}`;
}

/** One issue (the server's `issues` item, or FastAPI's stock `detail` item) as a sentence, or null. */
function issueSentence(field: string, type: unknown, limits: unknown): string | null {
  if (typeof type !== 'string' || WHOLE_REQUEST.has(field)) return null;
  const problem = problemFromServer(type, isRecord(limits) ? limits : {});
  return problem ? sentenceFor(field, problem) : null;
}

function stringFields(value: unknown, issues: unknown): FieldErrors {
  const out: FieldErrors = {};
  if (isRecord(value)) {
    for (const [name, message] of Object.entries(value)) {
      const text = typeof message === 'string' ? message : Array.isArray(message) && typeof message[0] === 'string' ? message[0] : '';
      if (text !== '') out[name] = humaneFieldMessage(name, text);
    }
  }
  if (Array.isArray(issues)) {
    for (const issue of issues) {
      if (!isRecord(issue) || typeof issue.field !== 'string') continue;
      const sentence = issueSentence(issue.field, issue.type, issue.limits);
      if (sentence) out[issue.field] = sentence;
    }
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
    const loc = item.loc.filter((part) => part !== 'body' && part !== 'query' && part !== 'path').map(String);
    const name = loc.length ? loc.join('.') : 'body';
    if (name in out) continue;
    out[name] = issueSentence(name, item.type, item.ctx) ?? humaneFieldMessage(name, item.msg);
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
      message: typeof err.message === 'string' && err.message !== '' && !looksRaw(err.message) ? err.message : fallback,
      fields: stringFields(err.fields, err.issues),
    };
  }
  if (isRecord(body) && 'detail' in body) {
    const fields = fieldsFromFastApiDetail(body.detail);
    return {
      status: httpStatus,
      code: httpStatus === 422 ? 'validation_error' : `http_${httpStatus}`,
      message: typeof body.detail === 'string' && !looksRaw(body.detail) ? body.detail : fallback,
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
    // Already a sentence naming its field (see humaneFieldMessage): shown as it is.
    else leftovers.push(message.endsWith('.') ? message : `${message}.`);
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
