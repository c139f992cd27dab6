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

// Short names for the generated operations. The generated names follow the
// backend's operationIds (FastAPI's defaults: <function>_<path>_<method>); if
// those change, `npm run generate` and fix only these lines.
export {
  loginApiV1AuthLoginPost as login,
  logoutApiV1AuthLogoutPost as logout,
  meApiV1MeGet as readMe,
  authSessionApiV1AuthSessionGet as readSession,
  healthApiV1HealthGet as health,
  listSubjectsApiV1SubjectsGet as listSubjects,
  createSubjectApiV1SubjectsPost as createSubject,
  getSubjectApiV1SubjectsSubjectIdGet as getSubject,
  updateSubjectApiV1SubjectsSubjectIdPatch as updateSubject,
  archiveSubjectApiV1SubjectsSubjectIdArchivePost as archiveSubject,
  restoreSubjectApiV1SubjectsSubjectIdRestorePost as restoreSubject,
  listUsersApiV1UsersGet as listUsers,
  createUserApiV1UsersPost as createUser,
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

type UnauthorizedHandler = () => void;
let unauthorizedHandler: UnauthorizedHandler | null = null;

/**
 * Register what to do when any call (other than the login itself) answers 401:
 * the session cookie is missing or expired. Returns a function that unregisters.
 */
export function onUnauthorized(handler: UnauthorizedHandler): () => void {
  unauthorizedHandler = handler;
  return () => {
    if (unauthorizedHandler === handler) unauthorizedHandler = null;
  };
}

client.interceptors.response.use((response, request) => {
  if (response.status === 401 && !new URL(request.url).pathname.endsWith('/auth/login')) {
    unauthorizedHandler?.();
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
  subjectProgressApiV1SubjectsSubjectIdProgressGet as getSubjectProgress,
  sessionReportApiV1SessionsSessionIdReportGet as getSessionReport,
  getTaskSamplesApiV1TasksTaskIdSamplesGet as getTaskSamples,
  cohortGroupsApiV1CohortsGroupsGet as getCohortGroups,
  cohortCompareApiV1CohortsCompareGet as compareCohorts,
  cohortCompareCsvApiV1CohortsCompareCsvGet as compareCohortsCsv,
  listAssessmentsApiV1SubjectsSubjectIdAssessmentsGet as listAssessments,
  createAssessmentApiV1SubjectsSubjectIdAssessmentsPost as createAssessment,
  deleteAssessmentApiV1SubjectsSubjectIdAssessmentsAssessmentIdDelete as deleteAssessment,
} from './generated/sdk.gen';
export type {
  AssessmentCreate,
  AssessmentList,
  AssessmentOut,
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
