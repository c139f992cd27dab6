import { useEffect, useState } from 'react';
import { Link, useSearchParams } from 'react-router';

import { call, compareCohorts, compareCohortsCsv, getCohortGroups, listSubjects, type CohortComparison } from '../api/client';
import type { CohortCompareData } from '../api/generated/types.gen';
import { DistributionChart } from '../components/charts/DistributionChart';
import { fmt, fmtP, fmtSigned } from '../components/charts/format';
import '../components/charts/charts.css';
import { axisKind } from '../components/charts/format';
import { Term } from '../components/Term';
import { setSearchParam } from '../searchParams';
import { termLabel } from '../glossary';
import { DASHBOARD_METRICS, type DashboardMetricKey } from '../metricCatalogue.gen';
import './subject.css';

/** The metrics a cohort can be compared on: the catalogue's dashboard metrics (generated). */
const METRICS: Array<[DashboardMetricKey, string]> = DASHBOARD_METRICS.map((k) => [k, termLabel(k, { withUnit: true })]);
const FILTER_VALUES: Record<string, string[]> = {
  mode: ['passive-driven', 'active-assisted', 'active-resisted'],
  direction: ['left-to-right', 'right-to-left'],
  pattern: ['bimanual', 'unilateral'],
};
type CompareQuery = NonNullable<CohortCompareData['query']>;
type GroupName = 'a' | 'b';

/** "ROB-1, rob-2  ROB-1" → ["ROB-1", "rob-2"]: the codes in a URL or typed list, trimmed, once each (ignoring case). */
export function parseCodes(raw: string | null | undefined): string[] {
  const seen = new Set<string>();
  const out: string[] = [];
  for (const part of (raw ?? '').split(/[\s,;]+/)) {
    const code = part.trim();
    if (!code || seen.has(code.toLowerCase())) continue;
    seen.add(code.toLowerCase());
    out.push(code);
  }
  return out;
}

/** A typed code checked against the subjects the server knows: the stored spelling, or an error naming the code. */
export async function lookUpCode(raw: string): Promise<{ code: string } | { error: string }> {
  const code = raw.trim();
  if (!code) return { error: 'Enter a subject code' };
  const r = await call(listSubjects({ query: { q: code, include_archived: true, page: 1, page_size: 25 } }));
  if (!r.ok) return { error: r.error.message };
  const hit = r.data.items.find((s) => s.code === code) ?? r.data.items.find((s) => s.code.toLowerCase() === code.toLowerCase());
  return hit ? { code: hit.code } : { error: `Unknown subject code ${code}` };
}

function CodePicker({ name, codes, onChange, serverError }: { name: GroupName; codes: string[]; onChange: (codes: string[]) => void; serverError?: string }) {
  const [text, setText] = useState('');
  const [error, setError] = useState<string | null>(null);
  const [busy, setBusy] = useState(false);
  const [suggestions, setSuggestions] = useState<string[]>([]);
  const inputId = `group-${name}-code-input`;
  const errorId = `group-${name}-codes-error`;

  // Suggestions while typing: one search request after a short pause.
  useEffect(() => {
    const q = text.trim();
    if (q.length < 1) {
      setSuggestions([]);
      return;
    }
    let cancelled = false;
    const timer = setTimeout(() => {
      void call(listSubjects({ query: { q, page: 1, page_size: 10 } })).then((r) => {
        if (!cancelled && r.ok) setSuggestions(r.data.items.map((s) => s.code));
      });
    }, 200);
    return () => {
      cancelled = true;
      clearTimeout(timer);
    };
  }, [text]);

  async function add() {
    const wanted = parseCodes(text);
    if (!wanted.length) {
      setError('Enter a subject code');
      return;
    }
    setBusy(true);
    const next = [...codes];
    const unknown: string[] = [];
    for (const w of wanted) {
      const r = await lookUpCode(w);
      if ('code' in r) {
        if (!next.some((c) => c.toLowerCase() === r.code.toLowerCase())) next.push(r.code);
      } else unknown.push(w);
    }
    setBusy(false);
    onChange(next);
    setText(unknown.join(' '));
    setError(unknown.length ? `Unknown subject code${unknown.length > 1 ? 's' : ''} ${unknown.join(', ')}` : null);
  }

  const shown = error ?? serverError ?? null;
  return (
    <div className="code-picker" data-testid={`group-${name}-codes`}>
      <label htmlFor={inputId}>Subject codes</label>
      <div className="code-picker__entry">
        <input
          id={inputId}
          data-testid={`group-${name}-code-input`}
          list={`${inputId}-list`}
          placeholder="e.g. S-001"
          autoComplete="off"
          value={text}
          aria-invalid={shown ? true : undefined}
          aria-describedby={shown ? errorId : undefined}
          onChange={(e) => {
            setText(e.target.value);
            setError(null);
          }}
          onKeyDown={(e) => {
            if (e.key === 'Enter' || e.key === ',') {
              e.preventDefault();
              void add();
            }
          }}
        />
        <datalist id={`${inputId}-list`}>
          {suggestions.map((c) => (
            <option key={c} value={c} />
          ))}
        </datalist>
        <button type="button" className="button" data-testid={`group-${name}-code-add`} disabled={busy} onClick={() => void add()}>
          Add
        </button>
      </div>
      {shown && (
        <span className="field__error" id={errorId} data-testid={`group-${name}-codes-error`} role="alert">
          {shown}
        </span>
      )}
      <ul className="code-picker__chips" aria-label={`Subjects in group ${name.toUpperCase()}`}>
        {codes.map((c) => (
          <li key={c} className="code-picker__chip" data-testid={`group-${name}-chip`}>
            {c}
            <button type="button" aria-label={`Remove ${c} from group ${name.toUpperCase()}`} onClick={() => onChange(codes.filter((x) => x !== c))}>
              ×
            </button>
          </li>
        ))}
      </ul>
    </div>
  );
}

function GroupPicker({
  name,
  params,
  set,
  labels,
  serverError,
}: {
  name: GroupName;
  params: URLSearchParams;
  set: (k: string, v: string) => void;
  labels: Array<{ label: string; n_subjects: number }>;
  serverError?: string;
}) {
  const byCodes = params.get(`${name}_by`) === 'codes';
  return (
    <fieldset className="filters cohort-group" data-testid={`group-${name}`}>
      <legend>Group {name.toUpperCase()}</legend>
      <label>
        Choose by
        <select data-testid={`group-${name}-by`} value={byCodes ? 'codes' : 'label'} onChange={(e) => set(`${name}_by`, e.target.value === 'codes' ? 'codes' : '')}>
          <option value="label">group label</option>
          <option value="codes">a list of subject codes</option>
        </select>
      </label>
      {byCodes ? (
        <CodePicker name={name} codes={parseCodes(params.get(`${name}_codes`))} onChange={(codes) => set(`${name}_codes`, codes.join(','))} serverError={serverError} />
      ) : (
        <label>
          Group label
          <select data-testid={`group-${name}-label`} value={params.get(`${name}_group`) ?? ''} onChange={(e) => set(`${name}_group`, e.target.value)}>
            <option value="">— choose —</option>
            {labels.map((g) => (
              <option key={g.label} value={g.label}>
                {g.label} ({g.n_subjects})
              </option>
            ))}
          </select>
        </label>
      )}
    </fieldset>
  );
}

/** /cohorts — two groups, one metric: distributions, rank-sum, paired first-vs-last, Hotelling's T². */
export function CohortPage() {
  const [params, setParams] = useSearchParams();
  const [labels, setLabels] = useState<Array<{ label: string; n_subjects: number }>>([]);
  const [result, setResult] = useState<CohortComparison | null>(null);
  const [error, setError] = useState<string | null>(null);
  const [fieldErrors, setFieldErrors] = useState<Record<string, string>>({});
  const [busy, setBusy] = useState(false);

  useEffect(() => {
    void call(getCohortGroups()).then((r) => {
      if (r.ok) setLabels(r.data.groups as Array<{ label: string; n_subjects: number }>);
    });
  }, []);

  function set(key: string, value: string) {
    setFieldErrors({});
    setSearchParam(setParams, key, value);
  }

  function query(): { query?: CompareQuery; problem?: string } {
    const q: CompareQuery = {
      metric: (params.get('metric') ?? 'score') as DashboardMetricKey,
      basis: params.get('basis') === 'last' ? 'last' : 'improvement',
    };
    for (const name of ['a', 'b'] as const) {
      if (params.get(`${name}_by`) === 'codes') {
        const codes = parseCodes(params.get(`${name}_codes`));
        if (!codes.length) return { problem: `Group ${name.toUpperCase()}: add at least one subject code.` };
        q[`${name}_codes`] = codes;
      } else {
        const label = params.get(`${name}_group`);
        if (!label) return { problem: `Choose group ${name.toUpperCase()}.` };
        q[`${name}_group`] = label;
      }
    }
    for (const f of ['mode', 'direction', 'pattern'] as const) {
      const v = params.get(f);
      if (v) q[f] = v;
    }
    return { query: q };
  }

  async function compare() {
    const { query: q, problem } = query();
    if (problem || !q) {
      setError(problem ?? null);
      return;
    }
    setBusy(true);
    const r = await call(compareCohorts({ query: q }));
    setBusy(false);
    if (r.ok) {
      setResult(r.data);
      setError(null);
      setFieldErrors({});
    } else {
      setResult(null);
      setError(r.error.message);
      setFieldErrors(r.error.fields);
    }
  }

  async function downloadCsv() {
    const { query: q } = query();
    if (!q) return;
    const r = await call(compareCohortsCsv({ query: q, parseAs: 'text' }));
    if (!r.ok) {
      setError(r.error.message);
      return;
    }
    const blob = new Blob([String(r.data)], { type: 'text/csv' });
    const url = URL.createObjectURL(blob);
    const a = document.createElement('a');
    a.href = url;
    a.download = `cohort-${q.metric}-${q.basis}.csv`;
    a.click();
    setTimeout(() => URL.revokeObjectURL(url), 1000);
  }

  const metricLabel = METRICS.find(([k]) => k === (result?.metric ?? params.get('metric') ?? 'score'))?.[1] ?? '';
  const valueLabel = result?.basis === 'last' ? `${metricLabel}, last session` : `Relative improvement (%)`;
  const chartKind = result?.basis === 'last' ? axisKind(result.metric) : 'free';

  return (
    <section className="cohort-page" aria-labelledby="cohort-heading">
      <div className="page-header">
        <h1 id="cohort-heading">Cohort comparison</h1>
      </div>
      <form
        className="no-print"
        data-testid="cohort-form"
        onSubmit={(e) => {
          e.preventDefault();
          void compare();
        }}
      >
        <div className="cohort-groups">
          <GroupPicker name="a" params={params} set={set} labels={labels} serverError={fieldErrors.a_codes} />
          <GroupPicker name="b" params={params} set={set} labels={labels} serverError={fieldErrors.b_codes} />
        </div>
        <div className="filters">
          <label>
            Metric
            <select data-testid="cohort-metric" value={params.get('metric') ?? 'score'} onChange={(e) => set('metric', e.target.value)}>
              {METRICS.map(([k, l]) => (
                <option key={k} value={k}>
                  {l}
                </option>
              ))}
            </select>
          </label>
          <label>
            Compare
            <select data-testid="cohort-basis" value={params.get('basis') ?? 'improvement'} onChange={(e) => set('basis', e.target.value === 'last' ? 'last' : '')}>
              <option value="improvement">each subject's relative improvement (I)</option>
              <option value="last">each subject's last-session value</option>
            </select>
          </label>
          {Object.entries(FILTER_VALUES).map(([f, values]) => (
            <label key={f}>
              {f === 'mode' ? 'Mode' : f === 'direction' ? 'Control direction' : 'Pattern'}
              <select value={params.get(f) ?? ''} onChange={(e) => set(f, e.target.value)}>
                <option value="">All</option>
                {values.map((v) => (
                  <option key={v}>{v}</option>
                ))}
              </select>
            </label>
          ))}
          <button type="submit" className="button button--primary" data-testid="cohort-compare" disabled={busy}>
            Compare
          </button>
          <button type="button" className="button" data-testid="cohort-csv" disabled={!result} onClick={() => void downloadCsv()}>
            Export CSV
          </button>
        </div>
      </form>
      {error && (
        <p className="alert alert--error" role="alert" data-testid="cohort-error">
          {error}
        </p>
      )}
      {result && (
        <div data-testid="cohort-result">
          <p className="muted">
            Compared: {result.basis_description}. Significance level {result.alpha}.
          </p>
          {result.notes.map((n) => (
            <p key={n} className="note" data-testid="cohort-note">
              {n}
            </p>
          ))}
          <div className="cohort-summary-grid">
            <DistributionChart a={result.groups[0]?.values ?? []} b={result.groups[1]?.values ?? []} label={valueLabel} kind={chartKind} />
            <table className="table table--compact" data-testid="cohort-summary">
              <thead>
                <tr>
                  <th scope="col">Group</th>
                  <th scope="col" className="num">n</th>
                  <th scope="col" className="num">Median</th>
                  <th scope="col" className="num">Q1–Q3</th>
                  <th scope="col" className="num">Mean ± SD</th>
                </tr>
              </thead>
              <tbody>
                {result.groups.map((g) => (
                  <tr key={g.name}>
                    <th scope="row">
                      {g.name}: {g.label}
                    </th>
                    <td className="num">{g.summary.n}</td>
                    <td className="num">{fmt(g.summary.median)}</td>
                    <td className="num">
                      {fmt(g.summary.q1)}–{fmt(g.summary.q3)}
                    </td>
                    <td className="num">
                      {fmt(g.summary.mean)} ± {fmt(g.summary.sd)}
                    </td>
                  </tr>
                ))}
              </tbody>
            </table>
          </div>

          <p className="cohort-headline" data-testid="cohort-headline">
            Difference between group A and group B: <Term id="p_value" /> ={' '}
            <strong data-testid="cohort-headline-p">{fmtP(result.rank_sum.pvalue)}</strong> (Wilcoxon rank-sum test)
            {result.rank_sum.significant == null
              ? ` — ${result.rank_sum.note ?? 'not computable'}.`
              : result.rank_sum.significant
                ? `, below ${result.alpha}: unlikely to be chance alone.`
                : `, not below ${result.alpha}: no clear difference.`}
          </p>

          <h2>Tests</h2>
          <div className="table-scroll">
          <table className="table table--compact" data-testid="cohort-tests">
            <thead>
              <tr>
                <th scope="col">Test</th>
                <th scope="col" className="num">n</th>
                <th scope="col" className="num">Statistic</th>
                <th scope="col" className="num">
                  <Term id="p_value" />
                </th>
                <th scope="col">Significant</th>
                <th scope="col">Note</th>
              </tr>
            </thead>
            <tbody>
              <tr data-testid="ranksum-row">
                <th scope="row">Wilcoxon rank-sum A vs B ({result.rank_sum.exact === false ? 'normal approx.' : 'exact, tie-aware'})</th>
                <td className="num">
                  {result.rank_sum.n_a} + {result.rank_sum.n_b}
                </td>
                <td className="num">W = {fmt(result.rank_sum.statistic, 1)}</td>
                <td className="num" data-testid="ranksum-p">
                  {fmtP(result.rank_sum.pvalue)}
                </td>
                <td>{result.rank_sum.significant == null ? '—' : result.rank_sum.significant ? 'yes' : 'no'}</td>
                <td className="note">{result.rank_sum.note ?? ''}</td>
              </tr>
              {result.paired.map((p) => (
                <tr key={`${p.group}-${p.method}`}>
                  <th scope="row">
                    Paired first vs last session, group {p.group} ({p.method === 't' ? 't test' : 'signed-rank'}); mean Δ {fmtSigned(p.mean_difference)}
                  </th>
                  <td className="num">{p.n}</td>
                  <td className="num">{fmt(p.statistic, 3)}</td>
                  <td className="num">{fmtP(p.pvalue)}</td>
                  <td>{p.significant == null ? '—' : p.significant ? 'yes' : 'no'}</td>
                  <td className="note">{p.note ?? ''}</td>
                </tr>
              ))}
              {result.hotelling.map((h) => (
                <tr key={`${h.test}-${h.group}`}>
                  <th scope="row">
                    {h.test === 'paired' ? `First vs last session, group ${h.group}` : 'Change, A vs B'}: <Term id="hotelling" />
                  </th>
                  <td className="num">{h.n}</td>
                  <td className="num">
                    T² = {fmt(h.t2, 3)}
                    {h.f != null && `, F(${h.df1}, ${h.df2}) = ${fmt(h.f, 3)}`}
                  </td>
                  <td className="num">{fmtP(h.pvalue)}</td>
                  <td>{h.significant == null ? '—' : h.significant ? 'yes' : 'no'}</td>
                  <td className="note">{h.note ?? ''}</td>
                </tr>
              ))}
            </tbody>
          </table>
          </div>

          <h2>Subjects</h2>
          <div className="table-scroll">
          <table className="table table--compact" data-testid="cohort-subjects">
            <thead>
              <tr>
                <th scope="col">Group</th>
                <th scope="col">Subject</th>
                <th scope="col" className="num">Sessions</th>
                <th scope="col" className="num">First</th>
                <th scope="col" className="num">Last</th>
                <th scope="col" className="num">Change per session</th>
                <th scope="col" className="num">
                  <Term id="relative_improvement_pct" withUnit />
                </th>
                <th scope="col">Note</th>
              </tr>
            </thead>
            <tbody>
              {result.subjects.map((r) => (
                <tr key={r.subject_id} data-testid="cohort-subject-row">
                  <td>{r.group}</td>
                  <td>
                    <Link to={`/subjects/${r.subject_id}`} data-testid="cohort-subject-link">
                      {r.code}
                    </Link>
                  </td>
                  <td className="num">{r.n_sessions}</td>
                  <td className="num">{fmt(r.first)}</td>
                  <td className="num">{fmt(r.last)}</td>
                  <td className="num">{fmtSigned(r.slope, 3)}</td>
                  <td className="num">{fmtSigned(r.improvement_pct, 1)}</td>
                  <td className="note">{r.note ?? ''}</td>
                </tr>
              ))}
            </tbody>
          </table>
          </div>
        </div>
      )}
    </section>
  );
}
