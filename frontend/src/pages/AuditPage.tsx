import { useCallback, useEffect, useState, type FormEvent } from 'react';

import { call } from '../api/client';
import { listAudit } from '../api/generated/sdk.gen';
import type { AuditEventOut, AuditPage as AuditPageData } from '../api/generated/types.gen';
import { DownloadError, downloadFile } from '../components/download';
import { userErrorText } from './UsersPage';
import './audit.css';

const PAGE_SIZE = 50;

/** Record types the trail uses, for the filter (any other can be typed in the API). */
const ENTITIES = ['subject', 'session', 'task', 'assessment', 'user', 'rig', 'cohort', 'audit'];

/** Common actions; a prefix such as "export" matches every export. */
const ACTIONS = [
  'auth',
  'auth.login',
  'auth.login_failed',
  'auth.logout',
  'user',
  'subject',
  'subject.view',
  'subject.update',
  'session',
  'session.report',
  'recording.view',
  'dashboard.view',
  'export',
  'assessment',
  'audit',
];

export interface AuditFilterValues {
  actor: string;
  action: string;
  entity: string;
  entityId: string;
  since: string; // datetime-local value, the browser's local time
  until: string;
}

const EMPTY: AuditFilterValues = { actor: '', action: '', entity: '', entityId: '', since: '', until: '' };

/** A datetime-local value (local time, no zone) as an ISO instant; '' stays ''. */
export function localToIso(value: string): string {
  if (!value) return '';
  const date = new Date(value);
  return Number.isNaN(date.getTime()) ? '' : date.toISOString();
}

/** The query string both the list and the CSV export take. */
export function auditQuery(filters: AuditFilterValues): Record<string, string> {
  const query: Record<string, string> = {};
  if (filters.actor.trim()) query.actor = filters.actor.trim();
  if (filters.action.trim()) query.action = filters.action.trim();
  if (filters.entity) query.entity = filters.entity;
  if (filters.entityId.trim()) query.entity_id = filters.entityId.trim();
  const since = localToIso(filters.since);
  const until = localToIso(filters.until);
  if (since) query.since = since;
  if (until) query.until = until;
  return query;
}

function whenText(at: string): string {
  const date = new Date(at);
  return Number.isNaN(date.getTime()) ? at : date.toLocaleString(undefined, { dateStyle: 'short', timeStyle: 'medium' });
}

function valueText(value: unknown): string {
  if (value === null || value === undefined) return '—';
  return typeof value === 'string' ? value : JSON.stringify(value);
}

/** A change as "field: before → after" lines; anything else as compact JSON. */
export function detailLines(detail: AuditEventOut['detail']): string[] {
  if (!detail) return [];
  const changes = detail.changes;
  const lines: string[] = [];
  if (changes && typeof changes === 'object' && !Array.isArray(changes)) {
    for (const [field, change] of Object.entries(changes as Record<string, unknown>)) {
      const c = change as { from?: unknown; to?: unknown } | null;
      lines.push(`${field}: ${valueText(c?.from)} → ${valueText(c?.to)}`);
    }
  }
  const rest = Object.entries(detail).filter(([k, v]) => k !== 'changes' && k !== 'fields' && v !== null);
  for (const [key, value] of rest) {
    const c = value as { from?: unknown; to?: unknown } | null;
    if (c && typeof c === 'object' && 'from' in c && 'to' in c) lines.push(`${key}: ${valueText(c.from)} → ${valueText(c.to)}`);
    else lines.push(`${key}: ${valueText(value)}`);
  }
  return lines;
}

/** /audit (administrators): who did what to which record, when and from where; filter, page, export. */
export function AuditPage() {
  const [form, setForm] = useState<AuditFilterValues>(EMPTY);
  const [applied, setApplied] = useState<AuditFilterValues>(EMPTY);
  const [page, setPage] = useState(1);
  const [data, setData] = useState<AuditPageData | null>(null);
  const [error, setError] = useState<string | null>(null);
  const [exporting, setExporting] = useState(false);
  const [exportMessage, setExportMessage] = useState<{ kind: 'done' | 'error'; text: string } | null>(null);

  const load = useCallback(async (filters: AuditFilterValues, pageNo: number) => {
    const result = await call(listAudit({ query: { ...auditQuery(filters), page: pageNo, page_size: PAGE_SIZE } }));
    if (result.ok) {
      setData(result.data);
      setError(null);
    } else setError(userErrorText(result.error));
  }, []);

  useEffect(() => {
    void load(applied, page);
  }, [load, applied, page]);

  function submit(event: FormEvent<HTMLFormElement>) {
    event.preventDefault();
    if (form.since && form.until && localToIso(form.until) <= localToIso(form.since)) {
      setError('To: must be after From.');
      return;
    }
    setPage(1);
    setApplied({ ...form });
  }

  async function exportCsv() {
    setExporting(true);
    setExportMessage(null);
    const query = new URLSearchParams(auditQuery(applied)).toString();
    try {
      const saved = await downloadFile(`/api/v1/audit.csv${query ? `?${query}` : ''}`, { fallbackName: 'audit.csv' });
      setExportMessage({ kind: 'done', text: `Saved ${saved.filename}.` });
    } catch (thrown) {
      setExportMessage({
        kind: 'error',
        text: thrown instanceof DownloadError ? thrown.message : 'The export could not be made.',
      });
    } finally {
      setExporting(false);
    }
  }

  const set = (key: keyof AuditFilterValues) => (event: { target: { value: string } }) =>
    setForm((f) => ({ ...f, [key]: event.target.value }));
  const pages = data ? Math.max(1, Math.ceil(data.total / PAGE_SIZE)) : 1;

  return (
    <section className="audit-page" data-testid="audit-page">
      <div className="page-header">
        <h1>Audit trail</h1>
      </div>
      <p className="audit-page__intro">
        Every sign-in, change, view and export, with who did it, when and from where. Entries cannot be changed or
        deleted; viewing and exporting this list is recorded too.
      </p>
      <form className="audit-filters" onSubmit={submit} data-testid="audit-filters">
        <div className="field">
          <label htmlFor="audit-actor">User (email)</label>
          <input id="audit-actor" type="text" data-testid="audit-actor" value={form.actor} onChange={set('actor')} maxLength={254} />
        </div>
        <div className="field">
          <label htmlFor="audit-action">Action</label>
          <input
            id="audit-action"
            type="text"
            data-testid="audit-action"
            list="audit-actions"
            value={form.action}
            onChange={set('action')}
            maxLength={64}
          />
          <datalist id="audit-actions">
            {ACTIONS.map((a) => (
              <option key={a} value={a} />
            ))}
          </datalist>
        </div>
        <div className="field">
          <label htmlFor="audit-entity">Record type</label>
          <select id="audit-entity" data-testid="audit-entity" value={form.entity} onChange={set('entity')}>
            <option value="">Any</option>
            {ENTITIES.map((e) => (
              <option key={e} value={e}>
                {e}
              </option>
            ))}
          </select>
        </div>
        <div className="field">
          <label htmlFor="audit-entity-id">Record id</label>
          <input id="audit-entity-id" type="text" data-testid="audit-entity-id" value={form.entityId} onChange={set('entityId')} maxLength={64} />
        </div>
        <div className="field">
          <label htmlFor="audit-since">From</label>
          <input id="audit-since" data-testid="audit-since" type="datetime-local" value={form.since} onChange={set('since')} />
        </div>
        <div className="field">
          <label htmlFor="audit-until">To</label>
          <input id="audit-until" data-testid="audit-until" type="datetime-local" value={form.until} onChange={set('until')} />
        </div>
        <div className="audit-filters__buttons">
          <button type="submit" className="button button--primary" data-testid="audit-apply">
            Show
          </button>
          <button
            type="button"
            className="button"
            data-testid="audit-clear"
            onClick={() => {
              setForm(EMPTY);
              setPage(1);
              setApplied(EMPTY);
            }}
          >
            Clear
          </button>
          <button type="button" className="button" data-testid="audit-export" disabled={exporting} onClick={() => void exportCsv()}>
            {exporting ? 'Exporting…' : 'Export CSV'}
          </button>
        </div>
      </form>
      {exportMessage ? (
        <p
          className={exportMessage.kind === 'done' ? 'alert alert--success' : 'alert alert--error'}
          role={exportMessage.kind === 'done' ? 'status' : 'alert'}
          data-testid="audit-export-message"
        >
          {exportMessage.text}
        </p>
      ) : null}
      {error ? (
        <p className="alert alert--error" role="alert" data-testid="audit-error">
          {error}
        </p>
      ) : null}
      {data === null && !error ? <p role="status">Loading…</p> : null}
      {data ? (
        <>
          <p className="audit-page__count" data-testid="audit-count">
            {data.total === 0 ? 'No entries match.' : `${data.total} ${data.total === 1 ? 'entry' : 'entries'}, newest first.`}
          </p>
          <table className="table audit-table" data-testid="audit-table">
            <thead>
              <tr>
                <th scope="col">When</th>
                <th scope="col">Who</th>
                <th scope="col">Action</th>
                <th scope="col">Record</th>
                <th scope="col">From</th>
                <th scope="col">Details</th>
              </tr>
            </thead>
            <tbody>
              {data.items.map((e) => (
                <tr key={e.id} data-testid={`audit-row-${e.id}`}>
                  <td className="audit-table__nowrap" title={e.at}>
                    {whenText(e.at)}
                  </td>
                  <td data-testid="audit-who">
                    {e.actor_email ?? (e.user_id !== null ? `user ${e.user_id}` : '—')}
                    {e.actor_role ? <span className="badge audit-table__role">{e.actor_role}</span> : null}
                  </td>
                  <td data-testid="audit-action-cell">
                    <code>{e.action}</code>
                  </td>
                  <td data-testid="audit-record">{e.entity_id ? `${e.entity} ${e.entity_id}` : e.entity}</td>
                  <td>{e.address ?? '—'}</td>
                  <td data-testid="audit-detail">
                    <ul className="audit-table__detail">
                      {detailLines(e.detail).map((line) => (
                        <li key={line}>{line}</li>
                      ))}
                    </ul>
                  </td>
                </tr>
              ))}
            </tbody>
          </table>
          <nav className="audit-pager" aria-label="Pages">
            <button type="button" className="button" data-testid="audit-prev" disabled={page <= 1} onClick={() => setPage(page - 1)}>
              Newer
            </button>
            <span data-testid="audit-page-of">
              Page {page} of {pages}
            </span>
            <button type="button" className="button" data-testid="audit-next" disabled={page >= pages} onClick={() => setPage(page + 1)}>
              Older
            </button>
          </nav>
        </>
      ) : null}
    </section>
  );
}
