"""Clinical assessments: Fugl-Meyer UE, Modified Ashworth, free-form measures, ROM (issue 8)."""

from __future__ import annotations

from datetime import date, datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from backend.schemas.common import StrictModel

__all__ = [
    "ASHWORTH_GRADES",
    "ASHWORTH_NUMERIC",
    "AshworthGrade",
    "AshworthScore",
    "AssessmentComparison",
    "AssessmentCreate",
    "AssessmentList",
    "AssessmentOut",
    "ComparisonRow",
    "Measure",
    "RomHistoryEntry",
]

#: Modified Ashworth grades, in order (Bohannon & Smith 1987).
ASHWORTH_GRADES: tuple[str, ...] = ("0", "1", "1+", "2", "3", "4")
#: The usual numeric coding for differences (1+ = 1.5).
ASHWORTH_NUMERIC: dict[str, float] = {"0": 0, "1": 1, "1+": 1.5, "2": 2, "3": 3, "4": 4}
AshworthGrade = Literal["0", "1", "1+", "2", "3", "4"]
FMA_MAX = 66
#: strict: a JSON number only (lax mode would read true/false as 1/0).
AngleDeg = Annotated[float, Field(ge=-180, le=180, allow_inf_nan=False, strict=True)]
#: How a range of motion was measured: on the rig (passive: the therapist moves the
#: handle; active: the subject does), or with a goniometer.
RomMethod = Literal["passive", "active", "goniometer"]


class AshworthScore(StrictModel):
    muscle_group: str = Field(min_length=1, max_length=100, examples=["elbow flexors"])
    side: Literal["left", "right"] | None = None
    grade: AshworthGrade = Field(description="0, 1, 1+, 2, 3 or 4")


class Measure(StrictModel):
    name: str = Field(min_length=1, max_length=100, examples=["grip strength"])
    value: float = Field(allow_inf_nan=False)
    unit: str = Field(default="", max_length=32, examples=["kg"])


def _recorded(field: str, schema: dict[str, Any]) -> dict[str, Any]:
    return {"required": [field], "properties": {field: schema}}


#: The rules the service enforces (422 naming the field), for the OpenAPI schema: what
#: JSON Schema can say as ``anyOf``, the rest in words.
ASSESSMENT_RULES: dict[str, Any] = {
    "description": (
        "Record at least one of fma_total, fma_items, ashworth, measures or a range of "
        "motion. assessed_on is not in the future. A side's range of motion is given as "
        "both its minimum and maximum or neither, the minimum below the maximum (within "
        "the rig's position limits when apply_rom is set, which needs a range of motion). "
        "fma_items add up to fma_total when both are given. A muscle group (and side) "
        "appears once in ashworth."
    ),
    "anyOf": [
        _recorded("fma_total", {"type": "integer"}),
        _recorded("fma_items", {"type": "object"}),
        _recorded("ashworth", {"type": "array", "minItems": 1}),
        _recorded("measures", {"type": "array", "minItems": 1}),
        *(
            _recorded(f"rom_{side}_{end}_deg", {"type": "number"})
            for side in ("left", "right")
            for end in ("min", "max")
        ),
    ],
}
#: fma_items as the validator takes them: at most 33 named items scored 0, 1 or 2.
FMA_ITEMS_SCHEMA: dict[str, Any] = {
    "maxProperties": 33,
    "propertyNames": {"pattern": "\\S"},
    "additionalProperties": {"enum": [0, 1, 2]},
}


def _fma_items_schema(schema: dict[str, Any]) -> None:
    schema["anyOf"][0].update(FMA_ITEMS_SCHEMA)


class AssessmentCreate(StrictModel):
    model_config = ConfigDict(json_schema_extra=ASSESSMENT_RULES)

    assessed_on: date
    timepoint: str | None = Field(
        default=None, max_length=32, description='Free label, e.g. "pre", "post", "follow-up"'
    )
    assessor: str = Field(min_length=1, max_length=200)
    notes: str | None = Field(default=None, max_length=10000)
    fma_total: int | None = Field(
        default=None, ge=0, le=FMA_MAX, description="Fugl-Meyer upper extremity total, 0–66"
    )
    fma_items: dict[str, Annotated[int, Field(strict=True)]] | None = Field(
        default=None,
        description="Optional FMA-UE item scores (0, 1 or 2 each, at most 33 items); "
        "their sum must equal fma_total when both are given",
        json_schema_extra=_fma_items_schema,
    )
    ashworth: list[AshworthScore] = Field(default_factory=list, max_length=40)
    measures: list[Measure] = Field(default_factory=list, max_length=100)
    rom_left_min_deg: AngleDeg | None = None
    rom_left_max_deg: AngleDeg | None = None
    rom_right_min_deg: AngleDeg | None = None
    rom_right_max_deg: AngleDeg | None = None
    rom_method: RomMethod | None = Field(
        default=None,
        description="How the range of motion was measured (needs a range of motion); "
        "passive and active (on the rig) need at least 5° per side",
    )

    @field_validator("fma_items")
    @classmethod
    def _items(cls, items: dict[str, int] | None) -> dict[str, int] | None:
        if items is None:
            return None
        if len(items) > 33:
            raise ValueError(f"Fugl-Meyer has 33 items; {len(items)} were given")
        bad = [k for k, v in items.items() if v not in (0, 1, 2) or not k.strip()]
        if bad:
            raise ValueError(
                f"Fugl-Meyer item scores must be 0, 1 or 2 (check: {', '.join(bad[:5])})"
            )
        return items

    @field_validator("timepoint", "notes")
    @classmethod
    def _blank_is_none(cls, value: str | None) -> str | None:
        return value or None


class AssessmentOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    subject_id: int
    assessed_on: date
    timepoint: str | None
    assessor: str
    notes: str | None
    fma_total: int | None
    fma_items: dict[str, int] | None
    ashworth: list[AshworthScore]
    measures: list[Measure]
    rom_left_min_deg: float | None
    rom_left_max_deg: float | None
    rom_right_min_deg: float | None
    rom_right_max_deg: float | None
    rom_method: RomMethod | None = None
    created_at: datetime


class ComparisonRow(BaseModel):
    """One quantity before and after ([KIM] Table III layout)."""

    key: str = Field(description='e.g. "fma_total", "ashworth:elbow flexors:left", "measure:grip"')
    label: str
    unit: str
    pre: float | None
    post: float | None
    difference: float | None = Field(description="post − pre, in the quantity's points/unit")
    percent: float | None = Field(description="(post − pre)/pre × 100; null when undefined")
    note: str | None = None


class AssessmentComparison(BaseModel):
    pre_id: int | None
    post_id: int | None
    pre_date: date | None
    post_date: date | None
    rows: list[ComparisonRow]
    note: str | None = None


class RomHistoryEntry(BaseModel):
    assessment_id: int
    assessed_on: date
    assessor: str
    rom_left_min_deg: float | None
    rom_left_max_deg: float | None
    rom_right_min_deg: float | None
    rom_right_max_deg: float | None
    rom_method: RomMethod | None = None
    left_span_deg: float | None
    right_span_deg: float | None


class AssessmentList(BaseModel):
    subject_id: int
    items: list[AssessmentOut] = Field(description="Oldest first")
    comparison: AssessmentComparison
    rom_history: list[RomHistoryEntry] = Field(
        description="Assessments that recorded a range of motion, oldest first"
    )
    current_rom: dict[str, float | None] = Field(
        description="The subject record's ROM (what the rig's position limits use)"
    )
