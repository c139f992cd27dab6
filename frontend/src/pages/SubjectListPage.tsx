import { useCallback, useEffect, useState } from 'react';
import { Link, useNavigate, useSearchParams } from 'react-router';

import { call, listSubjects, type SubjectPage } from '../api/client';
import './subject.css';

export const PAGE_SIZE = 25;
const SEARCH_DELAY_MS = 250;

const SEX_LABELS: Record<string, string> = { female: 'Female', male: 'Male', other: 'Other', undisclosed: 'Undisclosed' };
const SIDE_LABELS: Record<string, string> = { left: 'Left', right: 'Right', none: 'None' };

function positiveInt(raw: string | null, fallback: number): number {
  const value = Number(raw);
  return Number.isInteger(value) && value >= 1 ? value : fallback;
}

/**
 * /subjects: searchable, paginated list. Search, filter and page live in the URL.
 * A row opens the subject's page (the code is the real link, for the keyboard;
 * a click anywhere else on the row does the same); "Edit" opens the form.
 */
export function SubjectListPage() {
  const navigate = useNavigate();
  const [params, setParams] = useSearchParams();
  const q = params.get('q') ?? '';
  const includeArchived = params.get('archived') === '1';
  const page = positiveInt(params.get('page'), 1);
  const group = params.get('group') ?? '';

  const [search, setSearch] = useState(q);
  const [data, setData] = useState<SubjectPage | null>(null);
  const [error, setError] = useState<string | null>(null);
  const [loading, setLoading] = useState(true);

  const update = useCallback((changes: Record<string, string | null>) => {
    setParams(
      (prev) => {
        const next = new URLSearchParams(prev);
        for (const [key, value] of Object.entries(changes)) {
          if (value === null || value === '') next.delete(key);
          else next.set(key, value);
        }
        return next;
      },
      { replace: true },
    );
  }, [setParams]);

  // Typing updates the URL after a short pause; a new search starts on page 1.
  useEffect(() => {
    if (search.trim() === q) return;
    const timer = setTimeout(() => update({ q: search.trim(), page: null }), SEARCH_DELAY_MS);
    return () => clearTimeout(timer);
  }, [search, q, update]);

  useEffect(() => {
    let cancelled = false;
    setLoading(true);
    void call(
      listSubjects({
        query: { q: q || undefined, group: group || undefined, include_archived: includeArchived, page, page_size: PAGE_SIZE },
      }),
    ).then((result) => {
      if (cancelled) return;
      setLoading(false);
      if (result.ok) {
        setData(result.data);
        setError(null);
      } else {
        setError(result.error.message);
      }
    });
    return () => {
      cancelled = true;
    };
  }, [q, group, includeArchived, page]);

  const total = data?.total ?? 0;
  const pageCount = Math.max(1, Math.ceil(total / (data?.page_size ?? PAGE_SIZE)));
  const items = data?.items ?? [];

  return (
    <section aria-labelledby="subjects-heading">
      <div className="page-header">
        <h1 id="subjects-heading">Subjects</h1>
        <Link className="button button--primary" to="/subjects/new" data-testid="new-subject">
          New subject
        </Link>
      </div>

      <form className="toolbar" role="search" onSubmit={(e) => { e.preventDefault(); update({ q: search.trim(), page: null }); }}>
        <div className="field field--inline">
          <label htmlFor="subject-search">Search by code or group</label>
          <input
            id="subject-search"
            data-testid="subject-search"
            type="search"
            autoComplete="off"
            value={search}
            onChange={(e) => setSearch(e.target.value)}
          />
        </div>
        <label className="checkbox">
          <input
            type="checkbox"
            data-testid="include-archived"
            checked={includeArchived}
            onChange={(e) => update({ archived: e.target.checked ? '1' : null, page: null })}
          />
          Include archived
        </label>
      </form>

      {error && (
        <p className="alert alert--error" role="alert" data-testid="list-error">
          {error}
        </p>
      )}

      <table className="table" data-testid="subject-list" aria-busy={loading} aria-describedby="subject-count">
        <caption className="visually-hidden">Subjects</caption>
        <thead>
          <tr>
            <th scope="col">Code</th>
            <th scope="col">Group</th>
            <th scope="col">Year of birth</th>
            <th scope="col">Sex</th>
            <th scope="col">Impaired side</th>
            <th scope="col">Status</th>
            <th scope="col">
              <span className="visually-hidden">Actions</span>
            </th>
          </tr>
        </thead>
        <tbody>
          {items.map((subject) => (
            <tr
              key={subject.id}
              data-testid="subject-row"
              className={subject.archived_at ? 'row-link row--archived' : 'row-link'}
              onClick={(e) => {
                // The links in the row handle their own clicks; elsewhere the row opens the subject.
                if ((e.target as HTMLElement).closest('a, button, input, select')) return;
                if (window.getSelection()?.toString()) return;
                void navigate(`/subjects/${subject.id}`);
              }}
            >
              <th scope="row">
                <Link to={`/subjects/${subject.id}`} data-testid="subject-link">
                  {subject.code}
                </Link>
              </th>
              <td>{subject.group_label ?? '—'}</td>
              <td>{subject.year_of_birth ?? '—'}</td>
              <td>{subject.sex ? SEX_LABELS[subject.sex] : '—'}</td>
              <td>{subject.impaired_side ? SIDE_LABELS[subject.impaired_side] : '—'}</td>
              <td>{subject.archived_at ? <span className="badge badge--archived">Archived</span> : <span className="badge badge--active">Active</span>}</td>
              <td>
                <Link to={`/subjects/${subject.id}/edit`} data-testid="subject-edit-link" aria-label={`Edit ${subject.code}`}>
                  Edit
                </Link>
              </td>
            </tr>
          ))}
          {!loading && data && items.length === 0 && (
            <tr>
              <td colSpan={7} className="table__empty" data-testid="subject-empty">
                {q ? `No subjects match “${q}”.` : 'No subjects yet.'}
              </td>
            </tr>
          )}
        </tbody>
      </table>

      <nav className="pagination" aria-label="Pagination">
        <p id="subject-count" className="muted" aria-live="polite">
          {data ? `${total} subject${total === 1 ? '' : 's'} · page ${Math.min(page, pageCount)} of ${pageCount}` : loading ? 'Loading…' : ''}
        </p>
        <div className="pagination__buttons">
          <button type="button" className="button" data-testid="page-prev" disabled={page <= 1 || loading} onClick={() => update({ page: page - 1 > 1 ? String(page - 1) : null })}>
            ‹ Previous
          </button>
          <button type="button" className="button" data-testid="page-next" disabled={page >= pageCount || loading} onClick={() => update({ page: String(page + 1) })}>
            Next ›
          </button>
        </div>
      </nav>
    </section>
  );
}
