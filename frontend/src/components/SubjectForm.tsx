import type { FormEvent, ReactNode } from 'react';

import { Field } from './Field';
import {
  HAND_OPTIONS,
  SEX_OPTIONS,
  SIDE_OPTIONS,
  type ChoiceField,
  type FieldName,
  type FormValues,
  type NumberField,
} from '../pages/subjectForm';

export interface SubjectFormProps {
  values: FormValues;
  errors: Partial<Record<FieldName, string>>;
  formError: string | null;
  busy: boolean;
  submitLabel: string;
  onChange: (name: FieldName, value: string) => void;
  onSubmit: () => void;
  /** Extra buttons next to Save (archive / restore, cancel). */
  actions?: ReactNode;
}

const CURRENT_YEAR = new Date().getFullYear();

/** Create / edit form for a subject. Shows the server's validation messages next to each field. */
export function SubjectForm({ values, errors, formError, busy, submitLabel, onChange, onSubmit, actions }: SubjectFormProps) {
  function handleSubmit(event: FormEvent<HTMLFormElement>) {
    event.preventDefault();
    onSubmit();
  }

  const numberInput = (name: NumberField, label: string, hint: string, opts: { min: number; max: number; step: string }) => (
    <Field name={name} label={label} hint={hint} error={errors[name]}>
      {(control) => (
        <input
          {...control}
          type="number"
          inputMode="decimal"
          min={opts.min}
          max={opts.max}
          step={opts.step}
          value={values[name]}
          onChange={(e) => onChange(name, e.target.value)}
        />
      )}
    </Field>
  );

  const choice = (name: ChoiceField, label: string, options: ReadonlyArray<{ value: string; label: string }>) => (
    <Field name={name} label={label} error={errors[name]}>
      {(control) => (
        <select {...control} value={values[name]} onChange={(e) => onChange(name, e.target.value)}>
          <option value="">Not recorded</option>
          {options.map((option) => (
            <option key={option.value} value={option.value}>
              {option.label}
            </option>
          ))}
        </select>
      )}
    </Field>
  );

  const romInput = (name: NumberField, label: string) =>
    // The rig's hard limits (DUET_RIG_POSITION_*_DEG) bound these; the backend
    // knows them and names the field when a value lies outside.
    numberInput(name, label, 'within the rig', { min: -180, max: 180, step: 'any' });

  return (
    // noValidate: the backend is the judge; its 422 messages appear beside the fields.
    <form className="subject-form" data-testid="subject-form" noValidate onSubmit={handleSubmit}>
      {formError && (
        <p className="alert alert--error" role="alert" data-testid="form-error">
          {formError}
        </p>
      )}

      <fieldset>
        <legend>Identification</legend>
        <div className="grid grid--4">
          <Field name="code" label="Code" hint="required, e.g. P-017" error={errors.code}>
            {(control) => (
              <input
                {...control}
                type="text"
                autoComplete="off"
                spellCheck={false}
                aria-required="true"
                value={values.code}
                onChange={(e) => onChange('code', e.target.value)}
              />
            )}
          </Field>
          <Field name="group_label" label="Group" hint="e.g. control" error={errors.group_label}>
            {(control) => (
              <input {...control} type="text" autoComplete="off" value={values.group_label} onChange={(e) => onChange('group_label', e.target.value)} />
            )}
          </Field>
          {numberInput('year_of_birth', 'Year of birth', `1900–${CURRENT_YEAR}`, { min: 1900, max: CURRENT_YEAR, step: '1' })}
          {choice('sex', 'Sex', SEX_OPTIONS)}
        </div>
      </fieldset>

      <fieldset>
        <legend>Body and laterality</legend>
        <div className="grid grid--4">
          {numberInput('height_cm', 'Height (cm)', '50–250', { min: 50, max: 250, step: 'any' })}
          {numberInput('weight_kg', 'Weight (kg)', '20–300', { min: 20, max: 300, step: 'any' })}
          {choice('dominant_hand', 'Dominant hand', HAND_OPTIONS)}
          {choice('impaired_side', 'Impaired side', SIDE_OPTIONS)}
        </div>
      </fieldset>

      <fieldset>
        <legend>Range of motion</legend>
        <p className="fieldset__hint">
          Degrees. On each side the minimum must be less than the maximum, and both within what the rig can do
          (its hard limits): the rig never moves beyond them, whatever is recorded here.
        </p>
        <div className="grid grid--4">
          {romInput('rom_left_min_deg', 'Left min (°)')}
          {romInput('rom_left_max_deg', 'Left max (°)')}
          {romInput('rom_right_min_deg', 'Right min (°)')}
          {romInput('rom_right_max_deg', 'Right max (°)')}
        </div>
      </fieldset>

      <fieldset>
        <legend>Clinical</legend>
        <div className="grid grid--2">
          <Field name="diagnosis" label="Diagnosis" error={errors.diagnosis}>
            {(control) => <textarea {...control} rows={2} value={values.diagnosis} onChange={(e) => onChange('diagnosis', e.target.value)} />}
          </Field>
          <Field name="notes" label="Notes" error={errors.notes}>
            {(control) => <textarea {...control} rows={2} value={values.notes} onChange={(e) => onChange('notes', e.target.value)} />}
          </Field>
        </div>
      </fieldset>

      <div className="form-actions">
        <button type="submit" className="button button--primary" data-testid="subject-save" disabled={busy}>
          {busy ? 'Saving…' : submitLabel}
        </button>
        {actions}
      </div>
    </form>
  );
}
