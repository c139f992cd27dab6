"""The assessment catalogues as a TypeScript module for the front end (``make openapi``
writes ``frontend/src/assessmentCatalogue.gen.ts``; a test keeps the committed file equal
to this).

The Fugl-Meyer form and the Ashworth table are built from it, so the item names, their
allowed scores, the sections' maxima, the grades and the muscle groups live only in
training/assessments.py (issue 16 item 4)."""

from __future__ import annotations

import json

from training.assessments import (
    ASHWORTH_GRADES,
    ASHWORTH_MUSCLE_GROUPS,
    ASHWORTH_SIDES,
    FMA_MOTOR_MAX,
    FMA_SECTIONS,
)

__all__ = ["assessment_catalogue_typescript"]


def _ts(value: object) -> str:
    return json.dumps(value, ensure_ascii=False, indent=2)


def assessment_catalogue_typescript() -> str:
    sections = [
        {
            "key": s.key,
            "label": s.label,
            "motor": s.motor,
            "maxPoints": s.max_points,
            "items": [
                {"key": i.key, "group": i.group, "name": i.name, "scores": list(i.scores)}
                for i in s.items
            ],
        }
        for s in FMA_SECTIONS
    ]
    return "\n".join(
        [
            "// Generated from training/assessments.py by `make openapi`"
            " (python -m backend assessment-catalogue). Do not edit.",
            "",
            "export interface FmaItemEntry {",
            "  /** The key in fma_items. */",
            "  key: string;",
            "  /** The heading the item sits under on the form; '' when none. */",
            "  group: string;",
            "  name: string;",
            "  /** Allowed scores: 0, 1, 2 (the reflex items of A.I: 0 or 2). */",
            "  scores: number[];",
            "}",
            "",
            "export interface FmaSectionEntry {",
            "  key: string;",
            "  label: string;",
            "  /** Part of the motor total A–D (0–66); H and J are optional and apart. */",
            "  motor: boolean;",
            "  maxPoints: number;",
            "  items: FmaItemEntry[];",
            "}",
            "",
            f"export const FMA_SECTIONS: FmaSectionEntry[] = {_ts(sections)};",
            "",
            f"export const FMA_MOTOR_MAX = {FMA_MOTOR_MAX};",
            "",
            f"export const ASHWORTH_GRADES = {_ts(list(ASHWORTH_GRADES))} as const;",
            "",
            f"export const ASHWORTH_SIDES = {_ts(list(ASHWORTH_SIDES))} as const;",
            "",
            f"export const ASHWORTH_MUSCLE_GROUPS: string[] = {_ts(list(ASHWORTH_MUSCLE_GROUPS))};",
            "",
        ]
    )
