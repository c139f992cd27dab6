import { useEffect, useState } from 'react';
import { Link, useLocation, useNavigate, useParams } from 'react-router';

import {
  archiveSubject,
  call,
  createSubject,
  fieldErrorsFor,
  getSubject,
  restoreSubject,
  updateSubject,
  type Subject,
} from '../api/client';
import { SubjectForm } from '../components/SubjectForm';
import {
  FIELD_NAMES,
  emptyFormValues,
  formValuesToPayload,
  subjectToFormValues,
  type FieldName,
  type FormValues,
} from './subjectForm';

type Errors = Partial<Record<FieldName, string>>;

function focusFirstError(errors: Errors) {
  const first = FIELD_NAMES.find((name) => errors[name]);
  // After React has rendered the messages.
  if (first) requestAnimationFrame(() => document.getElementById(`field-${first}`)?.focus());
}

function formatDateTime(iso: string | null | undefined): string {
  if (!iso) return '';
  const date = new Date(iso);
  return Number.isNaN(date.getTime()) ? iso : date.toLocaleString(undefined, { dateStyle: 'medium', timeStyle: 'short' });
}

/** /subjects/new and /subjects/:id: create or edit one subject. */
export function SubjectFormPage() {
  const params = useParams();
  const subjectId = params.id === undefined ? null : Number(params.id);
  const isNew = subjectId === null;
  const navigate = useNavigate();
  const location = useLocation();

  const [subject, setSubject] = useState<Subject | null>(null);
  const [values, setValues] = useState<FormValues>(emptyFormValues);
  const [errors, setErrors] = useState<Errors>({});
  const [formError, setFormError] = useState<string | null>(null);
  // After a create, the new record arrives in the navigation state (no refetch needed).
  const navState = location.state as { status?: string; subject?: Subject } | null;
  const [status, setStatus] = useState<string | null>(navState?.status ?? null);
  const [loadError, setLoadError] = useState<string | null>(null);
  const [busy, setBusy] = useState(false);

  useEffect(() => {
    if (subjectId === null) {
      setSubject(null);
      setValues(emptyFormValues());
      return;
    }
    if (!Number.isInteger(subjectId) || subjectId < 1) {
      setLoadError('Subject not found.');
      return;
    }
    const given = navState?.subject;
    if (given && given.id === subjectId) {
      setSubject(given);
      setValues(subjectToFormValues(given));
      return;
    }
    let cancelled = false;
    setLoadError(null);
    void call(getSubject({ path: { subject_id: subjectId } })).then((result) => {
      if (cancelled) return;
      if (result.ok) {
        setSubject(result.data);
        setValues(subjectToFormValues(result.data));
      } else {
        setLoadError(result.error.status === 404 ? 'Subject not found.' : result.error.message);
      }
    });
    return () => {
      cancelled = true;
    };
    // navState is read only when the subject changes, on purpose.
    // eslint-disable-next-line react-hooks/exhaustive-deps -- navState read only when the subject changes
  }, [subjectId]);

  function onChange(name: FieldName, value: string) {
    setValues((prev) => ({ ...prev, [name]: value }));
    // Messages stay until the next save answers: the server is the judge, and a
    // message that vanishes while typing would claim a fix nobody has checked.
    setStatus(null);
  }

  async function onSubmit() {
    setFormError(null);
    setStatus(null);
    const { payload, errors: localErrors } = formValuesToPayload(values);
    if (Object.keys(localErrors).length > 0) {
      setErrors(localErrors);
      focusFirstError(localErrors);
      return;
    }
    setBusy(true);
    const result =
      subjectId === null
        ? await call(createSubject({ body: payload }))
        : await call(updateSubject({ path: { subject_id: subjectId }, body: payload }));
    setBusy(false);

    if (result.ok) {
      setErrors({});
      if (subjectId === null) {
        navigate(`/subjects/${result.data.id}`, { replace: true, state: { status: `Subject ${result.data.code} created.`, subject: result.data } });
      } else {
        setSubject(result.data);
        setValues(subjectToFormValues(result.data));
        setStatus('Changes saved.');
      }
      return;
    }
    const mapped = fieldErrorsFor(result.error, FIELD_NAMES);
    setErrors(mapped.fields);
    setFormError(mapped.formError);
    focusFirstError(mapped.fields);
  }

  async function onArchiveToggle() {
    if (!subject) return;
    setFormError(null);
    setStatus(null);
    setBusy(true);
    const path = { subject_id: subject.id };
    const archived = subject.archived_at != null;
    const result = archived ? await call(restoreSubject({ path })) : await call(archiveSubject({ path }));
    setBusy(false);
    if (result.ok) {
      setSubject(result.data);
      setStatus(archived ? 'Subject restored.' : 'Subject archived.');
    } else {
      setFormError(result.error.message);
    }
  }

  if (loadError) {
    return (
      <section>
        <p className="alert alert--error" role="alert" data-testid="form-error">
          {loadError}
        </p>
        <Link to="/subjects">Back to subjects</Link>
      </section>
    );
  }
  if (!isNew && !subject) {
    return (
      <p className="page-status" role="status">
        Loading…
      </p>
    );
  }

  const archived = subject?.archived_at != null;
  return (
    <section aria-labelledby="subject-heading">
      <div className="page-header">
        <div>
          <p className="breadcrumb">
            <Link to="/subjects">Subjects</Link> <span aria-hidden="true">›</span>
          </p>
          <h1 id="subject-heading">{isNew ? 'New subject' : `Subject ${subject?.code ?? ''}`}</h1>
          {subject && <Link to={`/subjects/${subject.id}/progress`} data-testid="subject-progress-link">Progress and assessments</Link>}
        </div>
        {subject && (
          <p className="muted meta">
            {archived ? (
              <span className="badge badge--archived" data-testid="subject-archived">
                Archived {formatDateTime(subject.archived_at)}
              </span>
            ) : (
              <span className="badge badge--active">Active</span>
            )}{' '}
            Last updated {formatDateTime(subject.updated_at)}
          </p>
        )}
      </div>
      <p className="status" role="status" data-testid="form-status">
        {status}
      </p>
      <SubjectForm
        values={values}
        errors={errors}
        formError={formError}
        busy={busy}
        submitLabel={isNew ? 'Create subject' : 'Save changes'}
        onChange={onChange}
        onSubmit={() => void onSubmit()}
        actions={
          <>
            <Link className="button" to="/subjects">
              {isNew ? 'Cancel' : 'Back to list'}
            </Link>
            {subject && (
              <button
                type="button"
                className="button button--secondary push-right"
                data-testid={archived ? 'subject-restore' : 'subject-archive'}
                disabled={busy}
                onClick={() => void onArchiveToggle()}
              >
                {archived ? 'Restore subject' : 'Archive subject'}
              </button>
            )}
          </>
        }
      />
    </section>
  );
}
