/**
 * The app's single entry to the backend API.
 *
 * Everything here comes from the client generated from the backend's OpenAPI
 * schema (src/api/generated, `npm run generate`); this module only adds the
 * "session expired" hook and the error normaliser. Base URL and
 * `credentials: 'include'` are set in ./client-config.ts, which the generated
 * client calls when it is created.
 */
import { client } from './generated/client.gen';
import { toApiError, type ApiError } from './errors';
import type { Me, SubjectOut } from './generated/types.gen';

export { client };

// The generated operations are named after the backend's route functions
// (operationId = function name, backend/app.py _operation_id); the few renamed
// here read better at the call site (readMe rather than me).
export {
  login,
  logout,
  logoutAll,
  me as readMe,
  authSession as readSession,
  health,
  listSubjects,
  createSubject,
  getSubject,
  updateSubject,
  archiveSubject,
  restoreSubject,
  listUsers,
  createUser,
} from './generated/sdk.gen';

export type {
  ErrorBody,
  Health,
  LoginRequest,
  LoginResponse,
  Me,
  SubjectCreate,
  SubjectOut as Subject,
  SubjectPage,
  SubjectUpdate,
  UserCreate,
  UserOut as User,
} from './generated/types.gen';
export type Role = Me['role'];
export type Sex = NonNullable<SubjectOut['sex']>;
export type DominantHand = NonNullable<SubjectOut['dominant_hand']>;
export type ImpairedSide = NonNullable<SubjectOut['impaired_side']>;
export { toApiError, fieldErrorsFor, type ApiError, type FieldErrors } from './errors';

/** The 401 codes of a login that ended (backend/api/deps.py): the front end says which. */
export const SESSION_END_CODES = ['session_idle', 'session_expired', 'session_revoked'] as const;
export type SessionEndCode = (typeof SESSION_END_CODES)[number];

/** How a login ended, from a 401 body or GET /auth/session: its code and the server's sentence. */
export interface SessionEnd {
  code: SessionEndCode;
  message: string | null;
}

/** Said when the server gave no sentence of its own (it always does today). */
const SESSION_END_FALLBACK: Record<SessionEndCode, string> = {
  session_idle: 'You were signed out after a while without activity. Please sign in again.',
  session_expired: 'Your sign-in has ended. Please sign in again.',
  session_revoked: 'You were signed out. Please sign in again.',
};

/** The plain sentence the login page shows for an ended login. */
export function sessionEndNotice(end: SessionEnd): string {
  return end.message?.trim() || SESSION_END_FALLBACK[end.code];
}

export function asSessionEnd(code: unknown, message: unknown): SessionEnd | null {
  return typeof code === 'string' && (SESSION_END_CODES as readonly string[]).includes(code)
    ? { code: code as SessionEndCode, message: typeof message === 'string' ? message : null }
    : null;
}

type UnauthorizedHandler = (ended: SessionEnd | null) => void;
let unauthorizedHandler: UnauthorizedHandler | null = null;

/**
 * Register what to do when any call (other than the login itself) answers 401:
 * the session cookie is missing, or the login ended (then how: idle, expired,
 * signed out). Returns a function that unregisters.
 */
export function onUnauthorized(handler: UnauthorizedHandler): () => void {
  unauthorizedHandler = handler;
  return () => {
    if (unauthorizedHandler === handler) unauthorizedHandler = null;
  };
}

async function sessionEndOf(response: Response): Promise<SessionEnd | null> {
  try {
    const body = (await response.clone().json()) as { error?: { code?: unknown; message?: unknown } };
    return asSessionEnd(body.error?.code, body.error?.message);
  } catch {
    return null;
  }
}

client.interceptors.response.use(async (response, request) => {
  if (response.status === 401 && !new URL(request.url).pathname.endsWith('/auth/login')) {
    const ended = await sessionEndOf(response);
    unauthorizedHandler?.(ended);
  }
  return response;
});

/** The result shape of every generated SDK call (with throwOnError false). */
interface SdkResult<T> {
  data?: T;
  error?: unknown;
  response?: Response;
}

export type Result<T> = { ok: true; data: T; response: Response } | { ok: false; error: ApiError; response?: Response };

/** Await a generated SDK call and fold its outcome into a tagged result. */
export async function call<T>(pending: Promise<SdkResult<T>>): Promise<Result<T>> {
  let result: SdkResult<T>;
  try {
    result = await pending;
  } catch (thrown) {
    return { ok: false, error: toApiError(thrown, 0) };
  }
  const { response } = result;
  if (response && response.ok) {
    return { ok: true, data: result.data as T, response };
  }
  return { ok: false, error: toApiError(result.error, response?.status), response };
}

// Dashboards, session report, cohorts and clinical assessments (issue 8).
export {
  subjectProgress as getSubjectProgress,
  sessionReport as getSessionReport,
  getTaskSamples,
  cohortGroups as getCohortGroups,
  cohortCompare as compareCohorts,
  cohortCompareCsv as compareCohortsCsv,
  listAssessments,
  createAssessment,
  deleteAssessment,
  getAssessment,
  updateAssessment,
  listAssessmentVersions,
} from './generated/sdk.gen';
export type {
  AssessmentCreate,
  AssessmentList,
  AssessmentOut,
  AssessmentVersionList,
  CohortComparison,
  HotellingOut,
  MetricInfo,
  PairedOut,
  PhaseEffect,
  ProgressSession,
  ProgressTask,
  SessionReport,
  SubjectProgress,
  TaskOut,
  TimelineItem,
  Trend,
} from './generated/types.gen';
