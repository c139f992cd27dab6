"""Clinical assessments: Fugl-Meyer UE item by item, Modified Ashworth, measures, ROM (issue 8,
issue 16 item 4). The item and muscle-group catalogues are training/assessments.py."""

from __future__ import annotations

from datetime import date, datetime
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    computed_field,
    create_model,
    field_validator,
)
from pydantic_core import PydanticCustomError

from backend.schemas.common import StrictModel
from training.assessments import (
    ASHWORTH_GRADES,
    ASHWORTH_NUMERIC,
    FMA_ITEMS,
    FMA_MOTOR_MAX,
    FmaItem,
    SectionScore,
    fma_scores,
)

__all__ = [
    "ASHWORTH_GRADES",
    "ASHWORTH_NUMERIC",
    "AshworthGrade",
    "AshworthScore",
    "AssessmentComparison",
    "AssessmentCreate",
    "AssessmentList",
    "AssessmentOut",
    "AssessmentVersionList",
    "AssessmentVersionOut",
    "ComparisonRow",
    "FmaItems",
    "FmaSectionScore",
    "Measure",
    "RomHistoryEntry",
    "section_text",
]

AshworthGrade = Literal["0", "1", "1+", "2", "3", "4"]
FMA_MAX = FMA_MOTOR_MAX
#: strict: a JSON number only (lax mode would read true/false as 1/0).
AngleDeg = Annotated[float, Field(ge=-180, le=180, allow_inf_nan=False, strict=True)]
#: How a range of motion was measured: on the rig (passive: the therapist moves the
#: handle; active: the subject does), or with a goniometer.
RomMethod = Literal["passive", "active", "goniometer"]


def _whole_number(value: object) -> object:
    # Literal alone would take true and 1.0 for 1 (JSON has no int/float distinction
    # for pydantic's lax mode): an item score is the JSON integer 0, 1 or 2.
    if value is not None and type(value) is not int:
        raise PydanticCustomError("int_type", "Input should be a whole number: 0, 1 or 2")
    return value


_Score2 = Annotated[Literal[0, 1, 2] | None, BeforeValidator(_whole_number)]
_Reflex = Annotated[Literal[0, 2] | None, BeforeValidator(_whole_number)]


def _item_description(item: FmaItem) -> str:
    group = f"{item.group} — " if item.group else ""
    return f"{item.section}: {group}{item.name} ({', '.join(map(str, item.scores))})"


#: One optional field per catalogue item, so the OpenAPI schema (and the TypeScript made
#: from it) names every item and its allowed scores, and a bad score or an unknown item is
#: a 422 naming ``fma_items.<item>``.
FmaItems: type[StrictModel] = create_model(  # type: ignore[call-overload]
    "FmaItems",
    __base__=StrictModel,
    __doc__="Fugl-Meyer UE item scores (training/assessments.py); leave an item out when "
    "it was not scored. Reflex items of A.I score 0 or 2, every other item 0, 1 or 2.",
    **{
        item.key: (
            _Reflex if item.scores == (0, 2) else _Score2,
            Field(default=None, description=_item_description(item)),
        )
        for item in FMA_ITEMS
    },
)


def section_text(key: str, points: int, max_points: int, missing: int) -> str:
    """ "A 18/36 — 4 items not scored": the one wording of a partial subtotal."""
    head = f"{key} {points}/{max_points}"
    if missing == 0:
        return head
    return f"{head} — {missing} item{'s' if missing != 1 else ''} not scored"


class FmaSectionScore(BaseModel):
    """A Fugl-Meyer section's subtotal (or the A–D total) computed from the items."""

    key: str = Field(description='"A", "B", "C", "D", "H", "JM", "JP" or "total" (A–D)')
    label: str
    points: int
    max_points: int
    scored: int = Field(description="Items scored")
    missing: int = Field(description="Items not scored; 0 when the section is complete")
    complete: bool
    text: str = Field(examples=["A 18/36 — 4 items not scored"])

    @classmethod
    def of(cls, s: SectionScore) -> FmaSectionScore:
        key = "A–D" if s.key == "total" else s.key
        return cls(
            key=s.key,
            label=s.label,
            points=s.points,
            max_points=s.max_points,
            scored=s.scored,
            missing=s.missing,
            complete=s.complete,
            text=section_text(key, s.points, s.max_points, s.missing),
        )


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
        "fma_total is computed from fma_items (the motor items A–D) when items are given; "
        "a typed fma_total that disagrees with them is refused, and the front end never "
        "sends one with items. A muscle group (and side) appears once in ashworth."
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


class AssessmentCreate(StrictModel):
    model_config = ConfigDict(json_schema_extra=ASSESSMENT_RULES)

    assessed_on: date
    timepoint: str | None = Field(
        default=None, max_length=32, description='Free label, e.g. "pre", "post", "follow-up"'
    )
    assessor: str = Field(min_length=1, max_length=200)
    notes: str | None = Field(default=None, max_length=10000)
    fma_total: int | None = Field(
        default=None,
        ge=0,
        le=FMA_MAX,
        description="Fugl-Meyer UE motor total (A–D), 0–66, for a record that has only the "
        "total; with fma_items leave it out (it is computed from the items)",
    )
    fma_items: FmaItems | None = Field(
        default=None, description="Item by item; partial entry allowed"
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
    version: int = Field(description="1 when recorded, +1 at each edit")
    updated_at: datetime | None

    @computed_field  # type: ignore[prop-decorator]
    @property
    def fma_sections(self) -> list[FmaSectionScore]:
        """Subtotals of the sections with at least one item scored, computed server-side."""
        return [FmaSectionScore.of(s) for s in fma_scores(self.fma_items or {})[0]]

    @computed_field  # type: ignore[prop-decorator]
    @property
    def fma_motor(self) -> FmaSectionScore | None:
        """The A–D total from the items (null for a total-only record or no motor items)."""
        total = fma_scores(self.fma_items or {})[1]
        return FmaSectionScore.of(total) if total else None


class AssessmentVersionOut(BaseModel):
    version: int
    superseded_at: datetime = Field(description="When an edit replaced this version")
    superseded_by: str | None = Field(description="Who edited it (email), if still known")
    content: AssessmentOut


class AssessmentVersionList(BaseModel):
    assessment_id: int
    current_version: int
    versions: list[AssessmentVersionOut] = Field(description="Earlier versions, newest first")


class ComparisonRow(BaseModel):
    """One quantity before and after ([KIM] Table III layout)."""

    key: str = Field(
        description='e.g. "fma_total", "fma:A" … "fma:JP", "ashworth:elbow flexors:left", '
        '"measure:grip"'
    )
    group: Literal["fugl_meyer", "ashworth", "measure", "rom"]
    label: str
    unit: str
    #: int for points and whole grades (never 28.0), float otherwise.
    pre: int | float | None
    post: int | float | None
    difference: int | float | None = Field(description="post − pre, in the quantity's points/unit")
    max_points: int | None = Field(default=None, description="Fugl-Meyer: the section's maximum")
    pre_missing: int | None = Field(default=None, description="Fugl-Meyer: items not scored before")
    post_missing: int | None = Field(default=None, description="Fugl-Meyer: items not scored after")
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
