"""Path and query parameter types every router uses (bounds from backend.schemas.common).

One definition each, so ``/subjects/9223372036854775808``, ``?page=400000000000000000``
or a NUL in ``?q=`` is a 422 naming the parameter on every route and every database,
instead of an overflow or a driver error (500) on some of them.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Path, Query

from backend.schemas.common import INT32_MAX, Text

__all__ = ["IdPath", "KeyPath", "OptionalIdQuery", "PageQuery", "PageSizeQuery"]

#: An integer row id in the path (subjects, assessments, rigs).
IdPath = Annotated[int, Path(ge=1, le=INT32_MAX)]
#: A UUID-like string id in the path (sessions, tasks): bounded, NUL refused.
KeyPath = Annotated[Text, Path(min_length=1, max_length=64)]
#: An optional integer id in the query string.
OptionalIdQuery = Annotated[int | None, Query(ge=1, le=INT32_MAX)]
#: 1-based page number: bounded so (page - 1) × page_size fits every database's OFFSET.
PageQuery = Annotated[int, Query(ge=1, le=INT32_MAX)]
PageSizeQuery = Annotated[int, Query(ge=1, le=200)]
