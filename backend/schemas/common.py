"""Shapes shared by every router: the error body, pages, and the bounded input types.

Every id and page number is a 32-bit signed integer at most (PostgreSQL ``integer``;
SQLite overflows at 64 bits in OFFSET arithmetic), and no text may carry a NUL
character (PostgreSQL text cannot store one). Refusing both here, once, turns what
used to be a database error (500) into a 422 naming the field.
"""

from __future__ import annotations

from collections.abc import Mapping
from datetime import date, datetime
from types import UnionType
from typing import Annotated, Any, Generic, TypeVar, Union, get_args, get_origin

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationInfo, field_validator

from contracts.defaults import INT32_MAX

T = TypeVar("T")

__all__ = [
    "INT32_MAX",
    "ErrorBody",
    "ErrorDetail",
    "ErrorIssue",
    "Id",
    "NulFreeModel",
    "Page",
    "StrictModel",
    "Text",
    "find_nul",
    "refuse_nul",
]

NUL_MESSAGE = "must not contain NUL (\\x00) characters"


def refuse_nul(value: str) -> str:
    if "\x00" in value:
        raise ValueError(NUL_MESSAGE)
    return value


#: Any text we store or query with: NUL refused.
Text = Annotated[str, AfterValidator(refuse_nul)]
#: A row id (subjects, rigs, assessments, …) anywhere in a body.
Id = Annotated[int, Field(ge=1, le=INT32_MAX)]


def find_nul(value: Any, path: str = "") -> str | None:
    """Where in a (nested) value a string or key holds NUL: '' for the value itself,
    'phases.0.name' for a nested one; None when there is none."""
    if isinstance(value, str):
        return path if "\x00" in value else None
    if isinstance(value, BaseModel):
        value = {name: getattr(value, name) for name in type(value).model_fields}
    if isinstance(value, Mapping):
        for key, item in value.items():
            where = f"{path}.{key}" if path else str(key)
            if isinstance(key, str) and "\x00" in key:
                return where
            found = find_nul(item, where)
            if found is not None:
                return found
    elif isinstance(value, (list, tuple, set, frozenset)):
        for index, item in enumerate(value):
            found = find_nul(item, f"{path}.{index}" if path else str(index))
            if found is not None:
                return found
    return None


class NulFreeModel(BaseModel):
    """No text anywhere inside a field (nested models, free-form dicts, lists) holds NUL.

    A check on every field, inherited, rather than a type on each str field: it also
    covers free-form JSON (heartbeat detail, task events), the training package's
    models nested in bodies (protocols), and any field added later."""

    @field_validator("*", mode="after")
    @classmethod
    def _no_nul(cls, value: Any) -> Any:
        where = find_nul(value)
        if where is not None:
            raise ValueError(f"{NUL_MESSAGE} (at {where})" if where else NUL_MESSAGE)
        return value


def _leaf_types(annotation: Any) -> set[Any]:
    """The classes a (possibly Optional / Annotated / union) annotation admits at the top."""
    origin = get_origin(annotation)
    if origin is Annotated:
        return _leaf_types(get_args(annotation)[0])
    if origin is Union or origin is UnionType:
        return set().union(*(_leaf_types(arg) for arg in get_args(annotation)))
    return {annotation}


class StrictModel(NulFreeModel):
    """Request bodies: unknown fields are an error, not silently dropped; a number is a
    JSON number and a date is text (pydantic's lax mode would read true/false as 1/0 and
    a number as a Unix time, both what the OpenAPI schema calls invalid)."""

    model_config = ConfigDict(extra="forbid", str_strip_whitespace=True)

    @field_validator("*", mode="before")
    @classmethod
    def _json_types(cls, value: Any, info: ValidationInfo) -> Any:
        if not isinstance(value, int | float) or info.field_name is None:
            return value
        types = _leaf_types(cls.model_fields[info.field_name].annotation) - {type(None)}
        if isinstance(value, bool) and bool not in types and types & {int, float}:
            raise ValueError("must be a number, not true or false")
        if types and types <= {datetime, date}:
            raise ValueError("must be a date as text, for example 2026-03-31")
        return value


class ErrorIssue(BaseModel):
    """One invalid field, machine-readable, so a client can word it in its own language."""

    field: str = Field(description="Dotted path of the field, e.g. height_cm or measures.0.value")
    type: str = Field(description="The kind of problem, e.g. less_than_equal, missing")
    limits: dict[str, float | str] = Field(
        default={}, description="The bounds that applied, e.g. {'le': 250}; never a pattern"
    )


class ErrorDetail(BaseModel):
    status: int
    code: str
    message: str
    fields: dict[str, str] = {}
    #: Request validation errors (422) only: one entry per field in ``fields``.
    issues: list[ErrorIssue] | None = None


class ErrorBody(BaseModel):
    """Every 4xx and 5xx response has this shape."""

    error: ErrorDetail


class Page(BaseModel, Generic[T]):
    items: list[T]
    total: int
    page: int
    page_size: int
