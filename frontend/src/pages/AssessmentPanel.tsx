import { useEffect, useState } from 'react';

import {
  call,
  createAssessment,
  listAssessments,
  listAssessmentVersions,
  updateAssessment,
  type AssessmentCreate,
  type AssessmentList,
  type AssessmentOut,
  type AssessmentVersionList,
} from '../api/client';
import { checkValue, sentenceFor } from '../api/errorsCatalog';
import { useOptionalUser } from '../auth';
import { fmt, fmtDate, fmtDateTime, fmtSigned } from '../components/charts/format';
import { Term } from '../components/Term';
import { AshworthTableInput, FuglMeyerFieldset } from './FuglMeyerForm';
import { ashworthBody, ashworthFrom, fmaSummary, itemsBody, points, signedPoints, type AshworthTable, type FmaScores } from './fuglMeyer';

interface MeasureRow {
  name: string;
  value: string;
  unit: string;
}

function romText(low: number | null | undefined, high: number | null | undefined): string {
  return low == null || high == null ? 'not recorded' : `${fmt(low, 0)}° to ${fmt(high, 0)}°`;
}

/** Fugl-Meyer totals are whole points; other measures keep one decimal. */
export function measureDigits(key: string): number {
  return key === 'fma_total' || key.startsWith('fma') ? 0 : 1;
}

type Row = AssessmentList['comparison']['rows'][number];
/** Points and grades as integers (an Ashworth 1+ keeps its .5); measures one decimal. */
function value(r: Row, v: number | null | undefined, signed = false): string {
  if (r.group === 'fugl_meyer' || r.group === 'ashworth') return signed ? signedPoints(v) : points(v);
  return signed ? fmtSigned(v, measureDigits(r.key)) : fmt(v, measureDigits(r.key));
}

/** "2 items not scored before" for a partial Fugl-Meyer section; '' when complete. */
function partialNote(r: Row): string {
  const parts = [
    [r.pre_missing, 'before'],
    [r.post_missing, 'after'],
  ]
    .filter(([n]) => typeof n === 'number' && n > 0)
    .map(([n, when]) => `${n} item${n === 1 ? '' : 's'} not scored ${when}`);
  return parts.length ? `partial: ${parts.join(', ')}` : '';
}

function FmaCell({ a }: { a: AssessmentOut }) {
  return (
    <>
      <span data-testid="assessment-fma-total">{fmaSummary(a)}</span>
      {a.fma_sections.length > 0 && (
        <span className="muted fma-sections" data-testid="assessment-fma-sections">
          {a.fma_sections.map((s) => (
            <span key={s.key} className={s.complete ? undefined : 'fma-partial'}>
              {s.text}
            </span>
          ))}
        </span>
      )}
    </>
  );
}

function History({ subjectId, assessment, onClose }: { subjectId: number; assessment: AssessmentOut; onClose: () => void }) {
  const [data, setData] = useState<AssessmentVersionList | null>(null);
  const [error, setError] = useState<string | null>(null);
  useEffect(() => {
    let cancelled = false;
    void call(listAssessmentVersions({ path: { subject_id: subjectId, assessment_id: assessment.id } })).then((r) => {
      if (cancelled) return;
      if (r.ok) setData(r.data);
      else setError(r.error.message);
    });
    return () => {
      cancelled = true;
    };
  }, [subjectId, assessment.id]);
  return (
    <section className="assessment-history" data-testid="assessment-history" aria-label={`Versions of the assessment of ${fmtDate(assessment.assessed_on)}`}>
      <h3>Versions of the assessment of {fmtDate(assessment.assessed_on)}</h3>
      {error && <p className="alert alert--error">{error}</p>}
      {data && (
        <table className="table table--compact">
          <thead>
            <tr>
              <th scope="col">Version</th>
              <th scope="col">Fugl-Meyer</th>
              <th scope="col">Assessor</th>
              <th scope="col">Notes</th>
              <th scope="col">Replaced</th>
            </tr>
          </thead>
          <tbody>
            <tr data-testid="assessment-version-row">
              <td>{assessment.version} (current)</td>
              <td>
                <FmaCell a={assessment} />
              </td>
              <td>{assessment.assessor}</td>
              <td>{assessment.notes ?? '—'}</td>
              <td>—</td>
            </tr>
            {data.versions.map((v) => (
              <tr key={v.version} data-testid="assessment-version-row">
                <td>{v.version}</td>
                <td>
                  <FmaCell a={v.content} />
                </td>
                <td>{v.content.assessor}</td>
                <td>{v.content.notes ?? '—'}</td>
                <td>
                  {fmtDateTime(v.superseded_at)}
                  {v.superseded_by && <span className="muted"> by {v.superseded_by}</span>}
                </td>
              </tr>
            ))}
          </tbody>
        </table>
      )}
      <button type="button" className="button" onClick={onClose}>
        Close versions
      </button>
    </section>
  );
}

const today = () => new Date().toISOString().slice(0, 10);
/** How a range of motion was measured (rig-measured entries say which way). */
const ROM_METHOD_TEXT: Record<string, string> = { passive: 'rig, passive', active: 'rig, active', goniometer: 'goniometer' };
const ROM_FIELDS = ['rom_left_min_deg', 'rom_left_max_deg', 'rom_right_min_deg', 'rom_right_max_deg'] as const;
const ROM_LABELS: Record<(typeof ROM_FIELDS)[number], string> = {
  rom_left_min_deg: 'Left, smallest angle (°)',
  rom_left_max_deg: 'Left, largest angle (°)',
  rom_right_min_deg: 'Right, smallest angle (°)',
  rom_right_max_deg: 'Right, largest angle (°)',
};

/** The subject's clinical assessments: before/after table, range-of-motion history, entry form. */
export function AssessmentPanel({ subjectId }: { subjectId: number }) {
  const [data, setData] = useState<AssessmentList | null>(null);
  const [loadError, setLoadError] = useState<string | null>(null);
  const [reload, setReload] = useState(0);
  // null: no form; 'new': a new assessment; an assessment: editing it.
  const [editing, setEditing] = useState<'new' | AssessmentOut | null>(null);
  const [history, setHistory] = useState<AssessmentOut | null>(null);

  useEffect(() => {
    let cancelled = false;
    void call(listAssessments({ path: { subject_id: subjectId } })).then((r) => {
      if (cancelled) return;
      if (r.ok) setData(r.data);
      else setLoadError(r.error.message);
    });
    return () => {
      cancelled = true;
    };
  }, [subjectId, reload]);

  return (
    <div data-testid="assessment-panel">
      <h2>Clinical assessments</h2>
      <div className="assessments">
      <div className="assessments__list">
      {loadError && <p className="alert alert--error">{loadError}</p>}
      {data && data.items.length === 0 && <p className="note">No assessments recorded yet.</p>}
      {data && data.items.length > 0 && (
        <table className="table table--compact" data-testid="assessment-list">
          <thead>
            <tr>
              <th scope="col">Date</th>
              <th scope="col">Time point</th>
              <th scope="col">
                <Term id="fugl_meyer" />
              </th>
              <th scope="col">Assessor</th>
              <th scope="col" className="no-print">
                <span className="visually-hidden">Actions</span>
              </th>
            </tr>
          </thead>
          <tbody>
            {data.items.map((a) => (
              <tr key={a.id} data-testid="assessment-row">
                <td>{fmtDate(a.assessed_on)}</td>
                <td>{a.timepoint ?? '—'}</td>
                <td>
                  <FmaCell a={a} />
                </td>
                <td>
                  {a.assessor}
                  {a.version > 1 && <span className="muted"> (version {a.version})</span>}
                </td>
                <td className="no-print actions">
                  <button type="button" className="button button--small" data-testid="assessment-edit" aria-label={`Edit the assessment of ${fmtDate(a.assessed_on)}`} onClick={() => setEditing(a)}>
                    Edit
                  </button>
                  {a.version > 1 && (
                    <button type="button" className="button button--small" data-testid="assessment-history-open" aria-label={`Versions of the assessment of ${fmtDate(a.assessed_on)}`} onClick={() => setHistory(a)}>
                      Versions
                    </button>
                  )}
                </td>
              </tr>
            ))}
          </tbody>
        </table>
      )}
      {history && <History key={`${history.id}-${history.version}`} subjectId={subjectId} assessment={history} onClose={() => setHistory(null)} />}
      </div>
      {data && (
        <>
          <div>
          <h3>
            <Term id="pre_post" />
          </h3>
          {data.comparison.note ? (
            <p className="note" data-testid="comparison-note">
              {data.comparison.note}
            </p>
          ) : (
            <table className="table table--compact" data-testid="comparison-table">
              <caption className="muted">
                {fmtDate(data.comparison.pre_date)} → {fmtDate(data.comparison.post_date)}
              </caption>
              <thead>
                <tr>
                  <th scope="col">Measure</th>
                  <th scope="col" className="num">Before</th>
                  <th scope="col" className="num">After</th>
                  <th scope="col" className="num">Change</th>
                  <th scope="col" className="num">Change (%)</th>
                </tr>
              </thead>
              <tbody>
                {data.comparison.rows.map((r) => (
                  <tr key={r.key} title={r.note ?? undefined} data-testid={`comparison-${r.key}`}>
                    <th scope="row">
                      {r.label}
                      {r.unit && <span className="muted"> ({r.unit}{r.max_points != null ? `, of ${r.max_points}` : ''})</span>}
                      {partialNote(r) && <span className="note fma-partial comparison-partial">{partialNote(r)}</span>}
                    </th>
                    <td className="num">{value(r, r.pre)}</td>
                    <td className="num">{value(r, r.post)}</td>
                    <td className="num">{value(r, r.difference, true)}</td>
                    <td className="num">{r.percent == null ? <span className="note">{r.note ? 'n/a' : '—'}</span> : fmtSigned(r.percent, 1)}</td>
                  </tr>
                ))}
              </tbody>
            </table>
          )}
          </div>
          <div>
          <h3>Range of motion</h3>
          <p className="muted" data-testid="current-rom">
            Current (the rig's limits): left {romText(data.current_rom.rom_left_min_deg, data.current_rom.rom_left_max_deg)}, right{' '}
            {romText(data.current_rom.rom_right_min_deg, data.current_rom.rom_right_max_deg)}
          </p>
          {data.rom_history.length > 0 ? (
            <table className="table table--compact" data-testid="rom-history">
              <thead>
                <tr>
                  <th scope="col">Date</th>
                  <th scope="col">Method</th>
                  <th scope="col" className="num">Left (°), span</th>
                  <th scope="col" className="num">Right (°), span</th>
                </tr>
              </thead>
              <tbody>
                {data.rom_history.map((h) => (
                  <tr key={h.assessment_id}>
                    <td>{fmtDate(h.assessed_on)}</td>
                    <td data-testid="rom-history-method">{h.rom_method ? ROM_METHOD_TEXT[h.rom_method] : '—'}</td>
                    <td className="num">
                      {fmt(h.rom_left_min_deg, 0)} to {fmt(h.rom_left_max_deg, 0)} ({fmt(h.left_span_deg, 0)})
                    </td>
                    <td className="num">
                      {fmt(h.rom_right_min_deg, 0)} to {fmt(h.rom_right_max_deg, 0)} ({fmt(h.right_span_deg, 0)})
                    </td>
                  </tr>
                ))}
              </tbody>
            </table>
          ) : (
            <p className="note">No range of motion measured in an assessment yet.</p>
          )}
          </div>
        </>
      )}
      </div>
      <div className="no-print">
        {editing ? (
          <AssessmentForm
            key={editing === 'new' ? 'new' : `${editing.id}-${editing.version}`}
            subjectId={subjectId}
            initial={editing === 'new' ? null : editing}
            onDone={() => {
              setEditing(null);
              setHistory(null);
              setReload((n) => n + 1);
            }}
            onCancel={() => setEditing(null)}
          />
        ) : (
          <button type="button" className="button" data-testid="assessment-new" onClick={() => setEditing('new')}>
            Record an assessment
          </button>
        )}
      </div>
    </div>
  );
}

function romStrings(a: AssessmentOut | null): Record<string, string> {
  const out: Record<string, string> = {};
  if (a) for (const f of ROM_FIELDS) if (a[f] != null) out[f] = String(a[f]);
  return out;
}

function AssessmentForm({ subjectId, initial, onDone, onCancel }: { subjectId: number; initial: AssessmentOut | null; onDone: () => void; onCancel: () => void }) {
  const user = useOptionalUser();
  const [date, setDate] = useState(initial?.assessed_on ?? today());
  const [timepoint, setTimepoint] = useState(initial?.timepoint ?? '');
  // The signed-in therapist is usually the assessor; the field stays editable.
  const [assessor, setAssessor] = useState(() => initial?.assessor ?? (user?.full_name?.trim() || user?.email) ?? '');
  const [scores, setScores] = useState<FmaScores>(() => ({ ...(initial?.fma_items ?? {}) }));
  // A record entered as a total alone (on paper, or before items existed) keeps its total
  // until items are scored: then the server computes it from them.
  const paperTotal = initial && !initial.fma_items && initial.fma_total != null ? initial.fma_total : null;
  const [notes, setNotes] = useState(initial?.notes ?? '');
  const [mas, setMas] = useState<AshworthTable>(() => ashworthFrom(initial?.ashworth ?? []).table);
  const [keptMas] = useState(() => ashworthFrom(initial?.ashworth ?? []).kept);
  const [measures, setMeasures] = useState<MeasureRow[]>(() => (initial?.measures ?? []).map((m) => ({ name: m.name, value: String(m.value), unit: m.unit ?? '' })));
  const [rom, setRom] = useState<Record<string, string>>(() => romStrings(initial));
  const [applyRom, setApplyRom] = useState(false);
  const [errors, setErrors] = useState<Record<string, string>>({});
  const [formError, setFormError] = useState<string | null>(null);
  const [busy, setBusy] = useState(false);

  async function submit() {
    const local: Record<string, string> = {};
    // The field catalog's checks: the same sentences the server's 422 issues become.
    const items = itemsBody(scores);
    const romBody: Record<string, number | null> = {};
    for (const f of ROM_FIELDS) {
      const raw = (rom[f] ?? '').trim();
      romBody[f] = raw === '' ? null : Number(raw);
      const romProblem = checkValue(f, raw);
      if (romProblem) local[f] = romProblem;
    }
    measures.forEach((m, i) => {
      if (m.value.trim() === '' || !Number.isFinite(Number(m.value))) local[`measures.${i}.value`] = sentenceFor(`measures.${i}.value`, { kind: 'not_a_number' });
    });
    if (Object.keys(local).length) {
      setErrors(local);
      setFormError('Some fields need attention.');
      return;
    }
    const body: AssessmentCreate = {
      assessed_on: date,
      timepoint: timepoint || null,
      assessor,
      notes: notes || null,
      fma_items: items,
      fma_total: items ? null : paperTotal,
      ashworth: ashworthBody(mas, keptMas),
      measures: measures.map((m) => ({ name: m.name, value: Number(m.value), unit: m.unit })),
      ...romBody,
    };
    setBusy(true);
    const r = await call(
      initial
        ? updateAssessment({ path: { subject_id: subjectId, assessment_id: initial.id }, query: { apply_rom: applyRom }, body })
        : createAssessment({ path: { subject_id: subjectId }, query: { apply_rom: applyRom }, body }),
    );
    setBusy(false);
    if (r.ok) {
      onDone();
      return;
    }
    setErrors(r.error.fields);
    setFormError(r.error.message);
  }

  const itemErrors = Object.entries(errors).filter(([k]) => k.startsWith('fma_items') || k === 'fma_total');
  const err = (name: string) =>
    errors[name] ? (
      <span className="field__error" data-testid={`assessment-error-${name}`}>
        {errors[name]}
      </span>
    ) : null;

  return (
    <form
      className="assessment-form"
      data-testid="assessment-form"
      onSubmit={(e) => {
        e.preventDefault();
        void submit();
      }}
    >
      <h3>{initial ? `Edit the assessment of ${fmtDate(initial.assessed_on)} (version ${initial.version})` : 'New assessment'}</h3>
      {initial && <p className="muted">Saving keeps this version in the assessment's history.</p>}
      {formError && (
        <p className="alert alert--error" role="alert" data-testid="assessment-form-error">
          {formError}
          {itemErrors.map(([k, v]) => (
            <span key={k} className="field__error" data-testid={`assessment-error-${k}`}>
              {' '}
              {k}: {v}
            </span>
          ))}
        </p>
      )}
      <div className="row">
        <label>
          Date <input type="date" required value={date} onChange={(e) => setDate(e.target.value)} />
        </label>
        <label>
          Time point <input data-testid="assessment-timepoint" placeholder="pre / post" value={timepoint} onChange={(e) => setTimepoint(e.target.value)} />
        </label>
      </div>
      <div className="row">
        <label>
          Assessor <input data-testid="assessment-assessor" value={assessor} onChange={(e) => setAssessor(e.target.value)} />
        </label>
        {err('assessor')}
      </div>
      {paperTotal != null && (
        <p className="note" data-testid="assessment-paper-total">
          Recorded as a Fugl-Meyer total only: {points(paperTotal)} points. Scoring items replaces it with their total.
        </p>
      )}
      <FuglMeyerFieldset scores={scores} onChange={setScores} />
      <fieldset>
        <legend>Modified Ashworth</legend>
        <AshworthTableInput table={mas} onChange={setMas} />
        {keptMas.length > 0 && (
          <p className="muted">
            Also kept as recorded: {keptMas.map((m) => `${m.muscle_group}${m.side ? ` (${m.side})` : ''} ${m.grade}`).join(', ')}
          </p>
        )}
        {Object.entries(errors)
          .filter(([k]) => k.startsWith('ashworth'))
          .map(([k, v]) => (
            <span key={k} className="field__error" data-testid={`assessment-error-${k}`}>
              {v}
            </span>
          ))}
      </fieldset>
      <fieldset>
        <legend>Other measures</legend>
        {measures.map((m, i) => (
          <div className="row" key={i}>
            <input aria-label="Name" placeholder="name" value={m.name} onChange={(e) => setMeasures(measures.map((x, j) => (j === i ? { ...x, name: e.target.value } : x)))} />
            <input aria-label="Value" placeholder="value" inputMode="decimal" value={m.value} onChange={(e) => setMeasures(measures.map((x, j) => (j === i ? { ...x, value: e.target.value } : x)))} />
            <input aria-label="Unit" placeholder="unit" value={m.unit} onChange={(e) => setMeasures(measures.map((x, j) => (j === i ? { ...x, unit: e.target.value } : x)))} />
            {err(`measures.${i}.value`)}
          </div>
        ))}
        <button type="button" className="button" onClick={() => setMeasures([...measures, { name: '', value: '', unit: '' }])}>
          Add measure
        </button>
      </fieldset>
      <fieldset>
        <legend>Range of motion (degrees)</legend>
        {[ROM_FIELDS.slice(0, 2), ROM_FIELDS.slice(2)].map((pair) => (
        <div className="row" key={pair[0]}>
          {pair.map((f) => (
            <label key={f}>
              {ROM_LABELS[f]}{' '}
              <input size={5} inputMode="decimal" data-testid={`assessment-${f}`} value={rom[f] ?? ''} onChange={(e) => setRom({ ...rom, [f]: e.target.value })} />
              {err(f)}
            </label>
          ))}
        </div>
        ))}
        <label className="checkbox">
          <input type="checkbox" checked={applyRom} onChange={(e) => setApplyRom(e.target.checked)} /> Also use as the subject's current range of motion (the rig's limits)
        </label>
      </fieldset>
      <label>
        Notes <textarea rows={2} value={notes} onChange={(e) => setNotes(e.target.value)} />
      </label>
      <div className="row">
        <button type="submit" className="button button--primary" data-testid="assessment-save" disabled={busy}>
          {initial ? 'Save changes' : 'Save assessment'}
        </button>
        <button type="button" className="button" onClick={onCancel}>
          Cancel
        </button>
      </div>
    </form>
  );
}
