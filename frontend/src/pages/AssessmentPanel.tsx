import { useEffect, useState } from 'react';

import { call, createAssessment, listAssessments, type AssessmentCreate, type AssessmentList } from '../api/client';
import { checkValue, sentenceFor } from '../api/errorsCatalog';
import { useOptionalUser } from '../auth';
import { fmt, fmtDate, fmtSigned } from '../components/charts/format';
import { Term } from '../components/Term';

const GRADES = ['0', '1', '1+', '2', '3', '4'] as const;
type Grade = (typeof GRADES)[number];
interface MasRow {
  muscle_group: string;
  side: '' | 'left' | 'right';
  grade: Grade;
}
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
  const [open, setOpen] = useState(false);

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
      <div>
      {loadError && <p className="alert alert--error">{loadError}</p>}
      {data && data.items.length === 0 && <p className="note">No assessments recorded yet.</p>}
      {data && data.items.length > 0 && (
        <table className="table table--compact" data-testid="assessment-list">
          <thead>
            <tr>
              <th scope="col">Date</th>
              <th scope="col">Time point</th>
              <th scope="col" className="num">
                <Term id="fugl_meyer" />
              </th>
              <th scope="col">Assessor</th>
            </tr>
          </thead>
          <tbody>
            {data.items.map((a) => (
              <tr key={a.id}>
                <td>{fmtDate(a.assessed_on)}</td>
                <td>{a.timepoint ?? '—'}</td>
                <td className="num">{a.fma_total ?? '—'}</td>
                <td>{a.assessor}</td>
              </tr>
            ))}
          </tbody>
        </table>
      )}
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
                  <tr key={r.key} title={r.note ?? undefined}>
                    <th scope="row">
                      {r.label}
                      {r.unit && <span className="muted"> ({r.unit})</span>}
                    </th>
                    <td className="num">{fmt(r.pre, measureDigits(r.key))}</td>
                    <td className="num">{fmt(r.post, measureDigits(r.key))}</td>
                    <td className="num">{fmtSigned(r.difference, measureDigits(r.key))}</td>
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
        {open ? (
          <AssessmentForm
            subjectId={subjectId}
            onDone={() => {
              setOpen(false);
              setReload((n) => n + 1);
            }}
            onCancel={() => setOpen(false)}
          />
        ) : (
          <button type="button" className="button" data-testid="assessment-new" onClick={() => setOpen(true)}>
            Record an assessment
          </button>
        )}
      </div>
    </div>
  );
}

function AssessmentForm({ subjectId, onDone, onCancel }: { subjectId: number; onDone: () => void; onCancel: () => void }) {
  const user = useOptionalUser();
  const [date, setDate] = useState(today());
  const [timepoint, setTimepoint] = useState('');
  // The signed-in therapist is usually the assessor; the field stays editable.
  const [assessor, setAssessor] = useState(() => (user?.full_name?.trim() || user?.email) ?? '');
  const [fma, setFma] = useState('');
  const [notes, setNotes] = useState('');
  const [mas, setMas] = useState<MasRow[]>([]);
  const [measures, setMeasures] = useState<MeasureRow[]>([]);
  const [rom, setRom] = useState<Record<string, string>>({});
  const [applyRom, setApplyRom] = useState(false);
  const [errors, setErrors] = useState<Record<string, string>>({});
  const [formError, setFormError] = useState<string | null>(null);
  const [busy, setBusy] = useState(false);

  async function submit() {
    const local: Record<string, string> = {};
    // The field catalog's checks: the same sentences the server's 422 issues become.
    const fmaValue = fma.trim() === '' ? null : Number(fma);
    const fmaProblem = checkValue('fma_total', fma);
    if (fmaProblem) local.fma_total = fmaProblem;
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
      fma_total: fmaValue,
      ashworth: mas.map((m) => ({ muscle_group: m.muscle_group, side: m.side || null, grade: m.grade })),
      measures: measures.map((m) => ({ name: m.name, value: Number(m.value), unit: m.unit })),
      ...romBody,
    };
    setBusy(true);
    const r = await call(createAssessment({ path: { subject_id: subjectId }, query: { apply_rom: applyRom }, body }));
    setBusy(false);
    if (r.ok) {
      onDone();
      return;
    }
    setErrors(r.error.fields);
    setFormError(r.error.message);
  }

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
      {formError && (
        <p className="alert alert--error" role="alert" data-testid="assessment-form-error">
          {formError}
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
      <div className="row">
        <label>
          Fugl-Meyer upper extremity total (whole points, 0–66){' '}
          <input data-testid="assessment-fma" inputMode="numeric" size={4} value={fma} onChange={(e) => setFma(e.target.value)} />
        </label>
        {err('fma_total')}
      </div>
      <fieldset>
        <legend>Modified Ashworth</legend>
        {mas.map((m, i) => (
          <div className="row" key={i}>
            <input aria-label="Muscle group" placeholder="muscle group" value={m.muscle_group} onChange={(e) => setMas(mas.map((x, j) => (j === i ? { ...x, muscle_group: e.target.value } : x)))} />
            <select aria-label="Side" value={m.side} onChange={(e) => setMas(mas.map((x, j) => (j === i ? { ...x, side: e.target.value as MasRow['side'] } : x)))}>
              <option value="">side</option>
              <option value="left">left</option>
              <option value="right">right</option>
            </select>
            <select aria-label="Grade" value={m.grade} onChange={(e) => setMas(mas.map((x, j) => (j === i ? { ...x, grade: e.target.value as Grade } : x)))}>
              {GRADES.map((g) => (
                <option key={g}>{g}</option>
              ))}
            </select>
            {err(`ashworth.${i}.muscle_group`)}
          </div>
        ))}
        <button type="button" className="button" onClick={() => setMas([...mas, { muscle_group: '', side: '', grade: '0' }])}>
          Add muscle group
        </button>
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
          Save assessment
        </button>
        <button type="button" className="button" onClick={onCancel}>
          Cancel
        </button>
      </div>
    </form>
  );
}
