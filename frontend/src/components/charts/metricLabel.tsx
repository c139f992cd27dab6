import type { ReactNode } from 'react';

import { GLOSSARY, type GlossaryId } from '../../glossary';
import { Term } from '../Term';

export interface MetricLike {
  key: string;
  label: string;
  unit: string;
}

function glossaryId(key: string): GlossaryId | null {
  return key in GLOSSARY ? (key as GlossaryId) : null;
}

/** A metric's label for the page: the glossary term (words first, symbol second, explanation on hover) when there is one. */
export function metricTerm(metric: MetricLike): ReactNode {
  const id = glossaryId(metric.key);
  return id ? <Term id={id} /> : metric.label;
}

/** Plain text for a chart axis (canvas text has no hover): words and unit, e.g. "Mean band error (°)", "Score (0–100)". */
export function axisTitle(metric: MetricLike): string {
  const id = glossaryId(metric.key);
  const words = id ? GLOSSARY[id].label : metric.label.replace(/\s*\(.*\)\s*$/, '');
  return metric.unit ? `${words} (${metric.unit})` : words;
}
