/**
 * The Fugl-Meyer and Ashworth form logic, kept out of the components so it is tested alone.
 * Items, scores, maxima, grades and muscle groups come from the generated catalogue
 * (training/assessments.py via `make openapi`); the server computes the stored totals,
 * these running subtotals only show the therapist where the form stands before saving.
 */
import type { AssessmentOut } from '../api/client';
import { ASHWORTH_GRADES, ASHWORTH_MUSCLE_GROUPS, ASHWORTH_SIDES, FMA_MOTOR_MAX, FMA_SECTIONS, type FmaSectionEntry } from '../assessmentCatalogue.gen';

/** item key → score; an item left out is not scored (0 is a score). */
export type FmaScores = Partial<Record<string, number>>;
export type AshworthGrade = (typeof ASHWORTH_GRADES)[number];
export type AshworthSide = (typeof ASHWORTH_SIDES)[number];
/** `${muscle group}|${side}` → grade; a cell left out was not tested. */
export type AshworthTable = Partial<Record<string, AshworthGrade>>;
export interface AshworthEntry {
  muscle_group: string;
  side: AshworthSide | null;
  grade: AshworthGrade;
}

export interface Subtotal {
  key: string;
  label: string;
  points: number;
  maxPoints: number;
  scored: number;
  missing: number;
}

/** "A 18/36 — 4 items not scored": the server's wording (FmaSectionScore.text). */
export function subtotalText(key: string, points: number, maxPoints: number, missing: number): string {
  const head = `${key} ${points}/${maxPoints}`;
  if (missing === 0) return head;
  return `${head} — ${missing} item${missing === 1 ? '' : 's'} not scored`;
}

export function sectionSubtotal(section: FmaSectionEntry, scores: FmaScores): Subtotal {
  const given = section.items.map((i) => scores[i.key]).filter((v): v is number => v !== undefined);
  return {
    key: section.key,
    label: section.label,
    points: given.reduce((a, b) => a + b, 0),
    maxPoints: section.maxPoints,
    scored: given.length,
    missing: section.items.length - given.length,
  };
}

/** The A–D total so far (scored motor items). */
export function motorSubtotal(scores: FmaScores): Subtotal {
  const parts = FMA_SECTIONS.filter((s) => s.motor).map((s) => sectionSubtotal(s, scores));
  return {
    key: 'A–D',
    label: 'Fugl-Meyer UE motor total (A–D)',
    points: parts.reduce((a, p) => a + p.points, 0),
    maxPoints: FMA_MOTOR_MAX,
    scored: parts.reduce((a, p) => a + p.scored, 0),
    missing: parts.reduce((a, p) => a + p.missing, 0),
  };
}

/** The body's fma_items: only the scored items; null when none is. */
export function itemsBody(scores: FmaScores): Record<string, number> | null {
  const out: Record<string, number> = {};
  for (const s of FMA_SECTIONS) {
    for (const i of s.items) {
      const v = scores[i.key];
      if (v !== undefined) out[i.key] = v;
    }
  }
  return Object.keys(out).length ? out : null;
}

export const cellKey = (group: string, side: AshworthSide) => `${group}|${side}`;

/** The table as the body's ashworth list (form order), plus entries kept from an edit. */
export function ashworthBody(table: AshworthTable, kept: AshworthEntry[] = []): AshworthEntry[] {
  const out: AshworthEntry[] = [];
  for (const group of ASHWORTH_MUSCLE_GROUPS) {
    for (const side of ASHWORTH_SIDES) {
      const grade = table[cellKey(group, side)];
      if (grade !== undefined) out.push({ muscle_group: group, side, grade });
    }
  }
  return [...out, ...kept];
}

/** An assessment's Ashworth grades split into the table and what the table has no cell for. */
export function ashworthFrom(entries: AssessmentOut['ashworth']): { table: AshworthTable; kept: AshworthEntry[] } {
  const table: AshworthTable = {};
  const kept: AshworthEntry[] = [];
  for (const e of entries) {
    const side = e.side ?? null;
    if (side !== null && ASHWORTH_MUSCLE_GROUPS.includes(e.muscle_group)) table[cellKey(e.muscle_group, side)] = e.grade;
    else kept.push({ muscle_group: e.muscle_group, side, grade: e.grade });
  }
  return { table, kept };
}

/** Points as whole numbers (never 28.0); an Ashworth 1+ difference keeps its half. */
export function points(value: number | null | undefined): string {
  if (value == null || !Number.isFinite(value)) return '—';
  return Number.isInteger(value) ? String(value) : value.toFixed(1);
}

export function signedPoints(value: number | null | undefined): string {
  if (value == null || !Number.isFinite(value)) return '—';
  const body = points(Math.abs(value));
  return value > 0 ? `+${body}` : value < 0 ? `−${body}` : body;
}

/** What the assessment list shows for Fugl-Meyer: the server's A–D text, or a typed total. */
export function fmaSummary(a: Pick<AssessmentOut, 'fma_motor' | 'fma_total'>): string {
  if (a.fma_motor) return a.fma_motor.text;
  if (a.fma_total != null) return `A–D ${points(a.fma_total)}/${FMA_MOTOR_MAX} (total only)`;
  return '—';
}
