from __future__ import annotations

from typing import Generic, TypeVar

from pydantic import BaseModel, ConfigDict

T = TypeVar("T")

__all__ = ["ErrorBody", "ErrorDetail", "Page", "StrictModel"]


class StrictModel(BaseModel):
    """Request bodies: unknown fields are an error, not silently dropped."""

    model_config = ConfigDict(extra="forbid", str_strip_whitespace=True)


class ErrorDetail(BaseModel):
    status: int
    code: str
    message: str
    fields: dict[str, str] = {}


class ErrorBody(BaseModel):
    """Every 4xx and 5xx response has this shape."""

    error: ErrorDetail


class Page(BaseModel, Generic[T]):
    items: list[T]
    total: int
    page: int
    page_size: int
