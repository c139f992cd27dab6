"""One error body for every failure: {"error": {status, code, message, fields}}."""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping, Sequence
from datetime import UTC, datetime
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from training.assessments import FMA_ITEM_BY_KEY, FMA_SECTIONS

__all__ = [
    "ApiError",
    "Conflict",
    "FieldValidationError",
    "Forbidden",
    "NotFound",
    "RateLimited",
    "Unauthorized",
    "install_error_handlers",
]

log = logging.getLogger(__name__)

_CODES = {
    400: "bad_request",
    401: "unauthorized",
    403: "forbidden",
    404: "not_found",
    405: "method_not_allowed",
    409: "conflict",
    413: "payload_too_large",
    415: "unsupported_media_type",
    422: "validation_error",
    429: "rate_limited",
}


class ApiError(Exception):
    status = 400
    code = "bad_request"

    def __init__(
        self,
        message: str,
        *,
        fields: Mapping[str, str] | None = None,
        headers: Mapping[str, str] | None = None,
    ) -> None:
        super().__init__(message)
        self.message = message
        self.fields = dict(fields or {})
        self.headers = dict(headers or {})


class Unauthorized(ApiError):
    status, code = 401, "unauthorized"


class Forbidden(ApiError):
    status, code = 403, "forbidden"


class NotFound(ApiError):
    status, code = 404, "not_found"


class Conflict(ApiError):
    status, code = 409, "conflict"


class FieldValidationError(ApiError):
    status, code = 422, "validation_error"


class RateLimited(ApiError):
    status, code = 429, "rate_limited"


def error_response(
    status: int,
    code: str,
    message: str,
    fields: Mapping[str, str] | None = None,
    headers: Mapping[str, str] | None = None,
) -> JSONResponse:
    body = {
        "error": {"status": status, "code": code, "message": message, "fields": dict(fields or {})}
    }
    return JSONResponse(body, status_code=status, headers=dict(headers or {}))


def _field_name(loc: Sequence[Any]) -> str:
    # ("body", "height_cm") → "height_cm"; ("query", "page") → "page"; the
    # whole body (malformed JSON, wrong top-level type) → "body".
    parts = [str(p) for p in loc if p not in ("body", "query", "path", "header", "cookie")]
    return ".".join(parts) if parts else str(loc[0]) if loc else "body"


# ------------------------------------------------------------------ wording
# What a person reads next to a field: its label and unit, never pydantic's
# "Input should be less than or equal to 250" nor a regular expression. The
# frontend keeps its own catalog (frontend/src/api/errorsCatalog.ts) and words
# the `issues` below the same way; these sentences serve every other client.

#: Field path (list indices as "*") → (label, unit). Unit "°" is written
#: without a space ("at most 180°"), others with one ("at most 250 cm").
FIELD_LABELS: dict[str, tuple[str, str]] = {
    "code": ("Code", ""),
    "year_of_birth": ("Year of birth", ""),
    "sex": ("Sex", ""),
    "height_cm": ("Height", "cm"),
    "weight_kg": ("Weight", "kg"),
    "dominant_hand": ("Dominant hand", ""),
    "impaired_side": ("Impaired side", ""),
    "diagnosis": ("Diagnosis", ""),
    "group_label": ("Group", ""),
    "notes": ("Notes", ""),
    "rom_left_min_deg": ("Left minimum", "°"),
    "rom_left_max_deg": ("Left maximum", "°"),
    "rom_right_min_deg": ("Right minimum", "°"),
    "rom_right_max_deg": ("Right maximum", "°"),
    "rom_method": ("Range-of-motion method", ""),
    "assessed_on": ("Date of the assessment", ""),
    "timepoint": ("Time point", ""),
    "assessor": ("Assessor", ""),
    "fma_total": ("Fugl-Meyer total", "points"),
    "fma_items": ("Fugl-Meyer item scores", ""),
    "ashworth.*.muscle_group": ("Ashworth muscle group", ""),
    "ashworth.*.side": ("Ashworth side", ""),
    "ashworth.*.grade": ("Ashworth grade", ""),
    "measures.*.name": ("Measure name", ""),
    "measures.*.value": ("Measure value", ""),
    "measures.*.unit": ("Measure unit", ""),
}

#: A pattern's meaning in words, per field (the pattern itself is never shown).
PATTERN_TEXT: dict[str, str] = {
    "code": "may use letters, digits, '-' and '_'",
}

#: Fields whose range reads better whole ("between 1900 and 2026"): path → (low, high()).
BETWEEN: dict[str, tuple[float, Callable[[], float]]] = {
    "year_of_birth": (1900, lambda: datetime.now(UTC).year),
    "fma_total": (0, lambda: 66),
}

#: The limits an issue carries to the client (a pattern is deliberately not one).
_LIMIT_KEYS = ("ge", "gt", "le", "lt", "min_length", "max_length", "expected")


def _catalog_key(field: str) -> str:
    return ".".join("*" if part.isdigit() else part for part in field.split("."))


def field_label(field: str) -> tuple[str, str]:
    """(label, unit) for a field path; an unknown one gets its last name in words."""
    if field.startswith("fma_items."):
        # One Fugl-Meyer item: named as on the form, with its section.
        key = field.removeprefix("fma_items.")
        item = FMA_ITEM_BY_KEY.get(key)
        if item is None:
            return f"Fugl-Meyer item {key}", ""
        section = next(s.label for s in FMA_SECTIONS if s.key == item.section)
        return f"Fugl-Meyer item “{item.name}” ({section})", ""
    known = FIELD_LABELS.get(_catalog_key(field))
    if known is not None:
        return known
    names = [part for part in field.split(".") if not part.isdigit()] or [field]
    words = names[-1].replace("_", " ").strip() or "value"
    for suffix, unit in ((" deg", "°"), (" cm", "cm"), (" kg", "kg"), (" ms", "ms"), (" s", "s")):
        if words.endswith(suffix):
            return words[: -len(suffix)].capitalize(), unit
    if words.endswith(" id"):
        words = words[:-3] + " ID"
    return words[:1].upper() + words[1:], ""


def _amount(value: Any, unit: str) -> str:
    text = f"{value:g}" if isinstance(value, float) else str(value)
    if not unit:
        return text
    return f"{text}{unit}" if unit == "°" else f"{text} {unit}"


def _choices(expected: str) -> str:
    return expected.replace("'", "")


def _sentence(text: str) -> str:
    return text[:1].upper() + text[1:] if text else text


def humane_message(field: str, err: Mapping[str, Any]) -> str:
    """One validation error as a sentence naming the field (and its unit)."""
    label, unit = field_label(field)
    kind = str(err.get("type", ""))
    ctx = err.get("ctx") or {}

    def limit(key: str) -> str:
        return _amount(ctx.get(key), unit)

    if kind == "missing":
        return f"{label} is required"
    if kind == "extra_forbidden":
        return f"{label} is not a field Duet knows"
    if kind in ("greater_than_equal", "greater_than", "less_than_equal", "less_than"):
        word = {
            "greater_than_equal": "at least",
            "greater_than": "more than",
            "less_than_equal": "at most",
            "less_than": "less than",
        }[kind]
        key = {
            "greater_than_equal": "ge",
            "greater_than": "gt",
            "less_than_equal": "le",
            "less_than": "lt",
        }[kind]
        between = BETWEEN.get(_catalog_key(field))
        if between is not None:
            low, high = between[0], between[1]()
            return f"{label} must be between {_amount(low, '')} and {_amount(high, unit)}"
        return f"{label} must be {word} {limit(key)}"
    if kind == "string_too_short":
        if ctx.get("min_length", 1) <= 1:
            return f"{label} is required"
        return f"{label} must have at least {ctx.get('min_length')} characters"
    if kind == "string_too_long":
        return f"{label} may have at most {ctx.get('max_length')} characters"
    if kind in ("too_long", "too_short"):
        word, key = ("at most", "max_length") if kind == "too_long" else ("at least", "min_length")
        return f"{label} may have {word} {ctx.get(key)} entries"
    if kind == "string_pattern_mismatch":
        words = PATTERN_TEXT.get(_catalog_key(field))
        return f"{label} {words}" if words else f"{label} has characters that are not allowed"
    if kind in ("int_parsing", "int_type", "int_from_float"):
        return f"{label} must be a whole number"
    if kind in ("float_parsing", "float_type", "number_type"):
        return f"{label} must be a number"
    if kind == "finite_number":
        return f"{label} must be a finite number"
    if kind in ("literal_error", "enum"):
        return f"{label} must be one of {_choices(str(ctx.get('expected', '')))}".rstrip()
    if kind in ("bool_parsing", "bool_type"):
        return f"{label} must be yes or no (true or false)"
    if kind.startswith("date") or kind.startswith("datetime"):
        return f"{label} must be a date, for example 2026-03-31"
    if kind in ("string_type", "dict_type", "list_type", "model_type", "model_attributes_type"):
        return f"{label} has the wrong form"
    if kind == "value_error":
        reason = str(err.get("msg", "")).removeprefix("Value error, ").strip()
        return _sentence(reason) if reason else f"{label} is not valid"
    return f"{label} is not valid"


def _issue(field: str, err: Mapping[str, Any]) -> dict[str, Any]:
    ctx = err.get("ctx") or {}
    limits = {k: ctx[k] for k in _LIMIT_KEYS if k in ctx and isinstance(ctx[k], int | float | str)}
    return {"field": field, "type": str(err.get("type", "")), "limits": limits}


def _validation_fields(
    errors: Sequence[Mapping[str, Any]],
) -> tuple[dict[str, str], list[dict[str, Any]]]:
    fields: dict[str, str] = {}
    issues: list[dict[str, Any]] = []
    for err in errors:
        name = _field_name(err.get("loc", ()))
        if err.get("type") == "json_invalid":
            name = "body"
            message = f"malformed JSON: {err.get('ctx', {}).get('error', 'cannot parse')}"
        else:
            message = humane_message(name, err)
        if name not in fields:
            fields[name] = message
            issues.append(_issue(name, err))
    return fields, issues


def install_error_handlers(app: FastAPI) -> None:
    @app.exception_handler(ApiError)
    async def _api_error(_request: Request, exc: ApiError) -> JSONResponse:
        return error_response(exc.status, exc.code, exc.message, exc.fields, exc.headers)

    @app.exception_handler(RequestValidationError)
    async def _validation(_request: Request, exc: RequestValidationError) -> JSONResponse:
        fields, issues = _validation_fields(exc.errors())
        summary = "; ".join(fields.values())
        # `issues`: the machine-readable side (field, kind, limits), so a client can word it itself.
        body = {
            "error": {
                "status": 422,
                "code": "validation_error",
                "message": f"Please check: {summary}",
                "fields": fields,
                "issues": issues,
            }
        }
        return JSONResponse(body, status_code=422)

    @app.exception_handler(StarletteHTTPException)
    async def _http(_request: Request, exc: StarletteHTTPException) -> JSONResponse:
        code = _CODES.get(exc.status_code, "error")
        message = exc.detail if isinstance(exc.detail, str) else code.replace("_", " ")
        return error_response(exc.status_code, code, message, headers=exc.headers)

    @app.exception_handler(Exception)
    async def _unexpected(_request: Request, exc: Exception) -> JSONResponse:
        log.exception("unhandled error", exc_info=exc)
        return error_response(500, "internal_error", "Internal server error")
