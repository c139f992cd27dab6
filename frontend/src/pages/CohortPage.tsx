import { useEffect, useState } from 'react';
import { useSearchParams } from 'react-router';

import { call, compareCohorts, compareCohortsCsv, getCohortGroups, type CohortComparison } from '../api/client';
import type { CohortCompareApiV1CohortsCompareGetData } from '../api/generated/types.gen';
import { DistributionChart } from '../components/charts/DistributionChart';
import { fmt, fmtP, fmtSigned } from '../components/charts/format';
import '../components/charts/charts.css';

const METRICS: Array<[string, string]> = [
  ['score', 'Score'],
  ['theta_bar_deg', 'Mean band error θ̄ (°)'],
  ['theta_sd_deg', 'Band RMS error θ_SD (°)'],
  ['omega_sd_dps', 'Velocity RMS error ω_SD (°/s)'],
  ['rom_deg', 'Range of motion (°)'],
  ['travel_deg', 'Travel distance (°)'],
  ['efficiency_index', 'Efficiency index'],
];
const FILTER_VALUES: Record<string, string[]> = {
  mode: ['passive-driven', 'active-assisted', 'active-resisted'],
  direction: ['left-to-right', 'right-to-left'],
  pattern: ['bimanual', 'unilateral'],
};
type CompareQuery = NonNullable<CohortCompareApiV1CohortsCompareGetData['query']>;
type Metric = 'score' | 'theta_bar_deg' | 'theta_sd_deg' | 'omega_sd_dps' | 'rom_deg' | 'travel_deg' | 'efficiency_index';

/** "3, 5 7" → [3, 5, 7]; anything else that is not a positive integer is reported. */
export function parseIds(raw: string): { ids: number[]; bad: string[] } {
  const parts = raw.split(/[\s,;]+/).filter(Boolean);
  const ids: number[] = [];
  const bad: string[] = [];
  for (const p of parts) {
    const n = Number(p);
    if (Number.isInteger(n) && n > 0) ids.push(n);
    else bad.push(p);
  }
  return { ids, bad };
}

function GroupPicker({ name, params, set, labels }: { name: 'a' | 'b'; params: URLSearchParams; set: (k: string, v: string) => void; labels: Array<{ label: string; n_subjects: number }> }) {
  const byIds = params.get(`${name}_by`) === 'ids';
  return (
    <fieldset className="filters" data-testid={`group-${name}`}>
      <legend>Group {name.toUpperCase()}</legend>
      <label>
        Choose by
        <select value={byIds ? 'ids' : 'label'} onChange={(e) => set(`${name}_by`, e.target.value === 'ids' ? 'ids' : '')}>
          <option value="label">group label</option>
          <option value="ids">subject ids</option>
        </select>
      </label>
      {byIds ? (
        <label>
          Subject ids
          <input data-testid={`group-${name}-ids`} placeholder="e.g. 3, 5, 8" value={params.get(`${name}_ids`) ?? ''} onChange={(e) => set(`${name}_ids`, e.target.value)} />
        </label>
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
  const [busy, setBusy] = useState(false);

  useEffect(() => {
    void call(getCohortGroups()).then((r) => {
      if (r.ok) setLabels(r.data.groups as Array<{ label: string; n_subjects: number }>);
    });
  }, []);

  function set(key: string, value: string) {
    setParams(
      (prev) => {
        const next = new URLSearchParams(prev);
        if (value) next.set(key, value);
        else next.delete(key);
        return next;
      },
      { replace: true },
    );
  }

  function query(): { query?: CompareQuery; problem?: string } {
    const q: CompareQuery = {
      metric: (params.get('metric') ?? 'score') as Metric,
      basis: params.get('basis') === 'last' ? 'last' : 'improvement',
    };
    for (const name of ['a', 'b'] as const) {
      if (params.get(`${name}_by`) === 'ids') {
        const { ids, bad } = parseIds(params.get(`${name}_ids`) ?? '');
        if (bad.length) return { problem: `Group ${name.toUpperCase()}: “${bad.join(', ')}” is not a subject id.` };
        if (!ids.length) return { problem: `Group ${name.toUpperCase()}: enter at least one subject id.` };
        q[`${name}_ids`] = ids;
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
    } else {
      setResult(null);
      setError(r.error.message);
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
  const valueLabel = result?.basis === 'last' ? `${metricLabel}, last session` : `Improvement I of ${metricLabel} (%)`;

  return (
    <section aria-labelledby="cohort-heading">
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
        <GroupPicker name="a" params={params} set={set} labels={labels} />
        <GroupPicker name="b" params={params} set={set} labels={labels} />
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
              <option value="improvement">each subject's relative improvement I</option>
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
          <div className="chart-grid">
            <DistributionChart a={result.groups[0]?.values ?? []} b={result.groups[1]?.values ?? []} label={valueLabel} />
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

          <h2>Tests</h2>
          <table className="table table--compact" data-testid="cohort-tests">
            <thead>
              <tr>
                <th scope="col">Test</th>
                <th scope="col" className="num">n</th>
                <th scope="col" className="num">Statistic</th>
                <th scope="col" className="num">p</th>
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
                    Hotelling T² on (θ̄, θ_SD, ω_SD), {h.test === 'paired' ? `first vs last, group ${h.group}` : 'change, A vs B'}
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

          <h2>Subjects</h2>
          <table className="table table--compact" data-testid="cohort-subjects">
            <thead>
              <tr>
                <th scope="col">Group</th>
                <th scope="col">Subject</th>
                <th scope="col" className="num">Sessions</th>
                <th scope="col" className="num">First</th>
                <th scope="col" className="num">Last</th>
                <th scope="col" className="num">Slope</th>
                <th scope="col" className="num">I (%)</th>
                <th scope="col">Note</th>
              </tr>
            </thead>
            <tbody>
              {result.subjects.map((r) => (
                <tr key={r.subject_id}>
                  <td>{r.group}</td>
                  <td>{r.code}</td>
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
      )}
    </section>
  );
}
