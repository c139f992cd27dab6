"""Subject record schemas. Only the pseudonymous code is required."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from backend.schemas.common import Page, StrictModel

__all__ = ["SubjectCreate", "SubjectOut", "SubjectPage", "SubjectUpdate", "check_rom_order"]

Sex = Literal["female", "male", "other", "undisclosed"]
Hand = Literal["left", "right", "ambidextrous"]
ImpairedSide = Literal["left", "right", "none"]
Code = Annotated[str, Field(min_length=1, max_length=32, pattern=r"^[A-Za-z0-9_-]+$")]
#: strict: a JSON number only (lax mode would read true/false as 1/0).
AngleDeg = Annotated[float, Field(ge=-180, le=180, allow_inf_nan=False, strict=True)]


#: Rules JSON Schema cannot state (it compares no two fields and knows no date or
#: deployment), stated in words; each is a 422 naming the field.
ROM_RULES = (
    "For each side, the minimum must be below the maximum, and both must lie within the "
    "rig's position limits (DUET_RIG_POSITION_MIN_DEG/MAX_DEG, by default -30 to 150°)."
)


def _state_rules(schema: dict[str, Any]) -> None:
    schema["description"] = f"{schema.get('description', '')}\n\n{ROM_RULES}".strip()


def _not_nullable(schema: dict[str, Any]) -> None:
    """``X | None`` in the schema as plain X: omitted means unchanged, null is refused."""
    schema.update(next(s for s in schema.pop("anyOf") if s.get("type") != "null"))


class _SubjectFields(StrictModel):
    model_config = ConfigDict(json_schema_extra=_state_rules)

    year_of_birth: int | None = Field(default=None, ge=1900, description="At most the current year")
    sex: Sex | None = None
    height_cm: float | None = Field(default=None, ge=50, le=250, allow_inf_nan=False)
    weight_kg: float | None = Field(default=None, ge=20, le=300, allow_inf_nan=False)
    dominant_hand: Hand | None = None
    impaired_side: ImpairedSide | None = None
    diagnosis: str | None = Field(default=None, max_length=2000)
    group_label: str | None = Field(default=None, max_length=64)
    notes: str | None = Field(default=None, max_length=10000)
    rom_left_min_deg: AngleDeg | None = None
    rom_left_max_deg: AngleDeg | None = None
    rom_right_min_deg: AngleDeg | None = None
    rom_right_max_deg: AngleDeg | None = None

    @field_validator("year_of_birth")
    @classmethod
    def _not_in_future(cls, value: int | None) -> int | None:
        year = datetime.now(UTC).year
        if value is not None and value > year:
            raise ValueError(f"Year of birth must be between 1900 and {year}")
        return value

    @field_validator("diagnosis", "group_label", "notes")
    @classmethod
    def _blank_is_none(cls, value: str | None) -> str | None:
        return value or None


def check_rom_order(values: dict[str, float | None]) -> dict[str, str]:
    """Field → message for every side whose minimum is not below its maximum."""
    errors: dict[str, str] = {}
    for side in ("left", "right"):
        low, high = values.get(f"rom_{side}_min_deg"), values.get(f"rom_{side}_max_deg")
        if low is not None and high is not None and low >= high:
            errors[f"rom_{side}_max_deg"] = (
                f"{side.capitalize()} maximum must be greater than the {side} minimum ({low:g}°)"
            )
    return errors


class SubjectCreate(_SubjectFields):
    code: Code


class SubjectUpdate(_SubjectFields):
    """Partial update: only the fields sent are changed; null clears a field (not the code,
    which every record keeps)."""

    # Not nullable in the schema: a null code is refused (422), so it is not offered.
    code: Code | None = Field(default=None, json_schema_extra=_not_nullable)


class SubjectOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    code: str
    year_of_birth: int | None
    sex: Sex | None
    height_cm: float | None
    weight_kg: float | None
    dominant_hand: Hand | None
    impaired_side: ImpairedSide | None
    diagnosis: str | None
    group_label: str | None
    notes: str | None
    rom_left_min_deg: float | None
    rom_left_max_deg: float | None
    rom_right_min_deg: float | None
    rom_right_max_deg: float | None
    created_at: datetime
    updated_at: datetime
    archived_at: datetime | None


class SubjectPage(Page[SubjectOut]):
    """One page of subjects, with the total count for pagination."""
