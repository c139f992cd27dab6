"""The metric catalogue as a TypeScript module for the front end (``make openapi`` writes
``frontend/src/metricCatalogue.gen.ts``; a test keeps the committed file equal to this).

The pages take labels, symbols, units, directions, explanations and decimals from it, so the
front end never keeps a second list of metrics (issue 15 item 3)."""

from __future__ import annotations

import json

from training import catalogue

__all__ = ["metric_catalogue_typescript"]


def _ts(value: object) -> str:
    return json.dumps(value, ensure_ascii=False)


def metric_catalogue_typescript() -> str:
    lines = [
        "// Generated from training/catalogue.py by `make openapi`"
        " (python -m backend metric-catalogue). Do not edit.",
        "",
        "export interface MetricEntry {",
        "  /** Column and JSON key at the public edge; the unit is in the name. */",
        "  key: string;",
        "  /** Plain words, shown first. */",
        "  label: string;",
        "  /** The paper's symbol, shown after the words; '' when there is none. */",
        "  symbol: string;",
        "  /** Unit as the data dictionary writes it (deg, deg/s, 0–100, 1, %). */",
        "  unit: string;",
        "  /** Unit as the pages show it ('°', '°/s'); '' for none. */",
        "  displayUnit: string;",
        "  better: 'higher' | 'lower';",
        "  source: string;",
        "  definition: string;",
        "  explanation: string;",
        "  /** Shown on the dashboards and the session report, offered for cohorts. */",
        "  dashboard: boolean;",
        "  needsTorques: boolean;",
        "  decimals: number;",
        "}",
        "",
        "export const METRIC_CATALOGUE = {",
    ]
    for m in catalogue.METRICS:
        fields = {
            "key": m.key,
            "label": m.label,
            "symbol": m.symbol,
            "unit": m.unit,
            "displayUnit": m.display_unit,
            "better": m.better,
            "source": m.source,
            "definition": m.definition,
            "explanation": m.explanation,
            "dashboard": m.dashboard,
            "needsTorques": m.needs_torques,
            "decimals": m.decimals,
        }
        lines.append(f"  {m.key}: {{")
        lines += [f"    {k}: {_ts(v)}," for k, v in fields.items()]
        lines.append("  },")
    lines += [
        "} as const satisfies Record<string, MetricEntry>;",
        "",
        "export type MetricKey = keyof typeof METRIC_CATALOGUE;",
        "",
        "/** The dashboards' metrics, in display order. */",
        f"export const DASHBOARD_METRICS = {_ts(list(catalogue.dashboard_keys()))} as const;",
        "",
        "export type DashboardMetricKey = (typeof DASHBOARD_METRICS)[number];",
        "",
        "/** Compared first vs last task of a phase ([LI] Table VI) and by Hotelling's T². */",
        f"export const PHASE_CHANGE_KEYS = {_ts(list(catalogue.PHASE_CHANGE_KEYS))} as const;",
        "",
    ]
    return "\n".join(lines)
