"""The adjustments table (``adjustments.csv`` in exports): one row per adaptation step.

One definition for both sides of the export: the backend writes rows with
:func:`adjustment_row` and documents :data:`ADJUSTMENT_COLUMNS` in the data
dictionary; ``python -m training adapt`` reads them back with
:func:`check_row`, re-computes each step (:mod:`training.recompute`) and says
whether it matches. Degrees and °/s in the columns, as the rest of the exports;
``record_json`` holds the whole record as uploaded (SI: rad, rad/s).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from pydantic import ValidationError

from .adjustment import AdjustmentRecord
from .recompute import ABS_TOL, REL_TOL, mismatches, recompute

__all__ = [
    "ADJUSTMENT_COLUMNS",
    "LEAD_COLUMNS",
    "RowCheck",
    "adjustment_row",
    "check_row",
    "loads_rows",
]

#: The task a step belongs to (filled by the writer, not from the record).
LEAD_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("session_id", "—", "training session UUID"),
    ("task_id", "—", "the task whose metrics gave this step (it set the next task's difficulty)"),
    ("phase_index", "—", "phase number in the protocol, from 0"),
    ("task_index", "—", "task number in the phase, from 0"),
    ("attempt", "—", "attempt number of this task, from 1"),
    ("kind", "—", "practice or task"),
)

#: (name, unit, meaning) of every column, in order.
ADJUSTMENT_COLUMNS: tuple[tuple[str, str, str], ...] = (
    *LEAD_COLUMNS,
    ("band_metric", "—", "band metric behind the first indicator: theta_bar or theta_sd"),
    ("velocity_metric", "—", "velocity metric behind the second indicator: omega_sd or omega_md"),
    ("input_band_error_deg", "deg", "the task's band error (θ̄ or θ_SD, per band_metric)"),
    ("input_velocity_error_dps", "deg/s", "the task's velocity error (ω_SD or ω_MD)"),
    ("input_score", "points", "the task's score S, 0–100 ([LI] Eq. 22)"),
    ("band_error_target_deg", "deg", "band error at which its indicator is 0"),
    ("band_error_threshold_deg", "deg", "band error deviation counted as one full step"),
    ("velocity_error_target_dps", "deg/s", "velocity error at which its indicator is 0"),
    ("velocity_error_threshold_dps", "deg/s", "velocity error deviation of one full step"),
    ("score_target", "points", "score S* at which the score indicator is 0"),
    ("score_threshold", "points", "score deficit of one full step"),
    ("weight_band", "1", "ω of the band indicator ([MIAO] Eq. 15)"),
    ("weight_velocity", "1", "ω of the velocity indicator"),
    ("weight_score", "1", "ω of the score indicator"),
    ("indicator_band_error", "1", "e'_band, normalised and saturated to [−1, 1] ([MIAO] Eq. 12)"),
    ("indicator_velocity_error", "1", "e'_vel ([MIAO] Eq. 13)"),
    ("indicator_score_deficit", "1", "e'_score = (S* − S)/threshold, saturated ([MIAO] Eq. 14)"),
    ("contribution_band_error", "1", "ω_band·e'_band, a term of Δk"),
    ("contribution_velocity_error", "1", "ω_vel·e'_vel, a term of Δk"),
    ("contribution_score_deficit", "1", "ω_score·e'_score, a term of Δk"),
    ("delta_k", "1", "Δk, the sum of the terms ([MIAO] Eq. 15); > 0 eases the next task"),
    ("direction", "—", "easier (Δk > 0), harder (Δk < 0) or unchanged"),
    ("before_band_width_deg", "deg", "band width d this task ran at"),
    ("before_speed_dps", "deg/s", "ramp speed v this task ran at"),
    ("before_peak_scale", "1", "amplitude scale s this task ran at"),
    ("after_band_width_deg", "deg", "band width d set for the next task: d·e^(g_d·Δk), bounded"),
    ("after_speed_dps", "deg/s", "ramp speed v set for the next task: v·e^(−g_v·Δk), bounded"),
    ("after_peak_scale", "1", "amplitude scale s set for the next task: s·e^(−g_s·Δk), bounded"),
    ("clipped", "—", "True when a therapist bound or the maximum step held a parameter"),
    ("clipped_at", "—", "parameter:limit pairs that held, ';'-separated (limit: min, max, step)"),
    ("record_version", "—", "version of the record format (1)"),
    ("record_json", "—", "the whole record as uploaded (SI units; config, bounds, gains)"),
)
_NAMES = tuple(name for name, _, _ in ADJUSTMENT_COLUMNS)

# The columns a reader may edit (or get wrong) that feed the re-computation.
_DEG_INPUTS = {
    "input_band_error_deg": ("inputs", "band_error_rad"),
    "input_velocity_error_dps": ("inputs", "velocity_error_rad_s"),
    "band_error_target_deg": ("config", "band_error_target_rad"),
    "band_error_threshold_deg": ("config", "band_error_threshold_rad"),
    "velocity_error_target_dps": ("config", "velocity_error_target_rad_s"),
    "velocity_error_threshold_dps": ("config", "velocity_error_threshold_rad_s"),
}
_PLAIN_INPUTS = {
    "input_score": ("inputs", "score"),
    "score_target": ("config", "score_target"),
    "score_threshold": ("config", "score_threshold"),
    "weight_band": ("config", "weight_band"),
    "weight_velocity": ("config", "weight_velocity"),
    "weight_score": ("config", "weight_score"),
    "before_band_width_deg": ("before", "band_width_deg"),
    "before_speed_dps": ("before", "speed_dps"),
    "before_peak_scale": ("before", "peak_scale"),
}
# The computed columns and the record field each one shows.
_OUTPUTS = {
    "indicator_band_error": "indicators.band_error",
    "indicator_velocity_error": "indicators.velocity_error",
    "indicator_score_deficit": "indicators.score_deficit",
    "contribution_band_error": "contributions.band_error",
    "contribution_velocity_error": "contributions.velocity_error",
    "contribution_score_deficit": "contributions.score_deficit",
    "delta_k": "delta_k",
    "after_band_width_deg": "after.band_width_deg",
    "after_speed_dps": "after.speed_dps",
    "after_peak_scale": "after.peak_scale",
}


def _clipped_text(clipped_at: Mapping[str, str]) -> str:
    return ";".join(f"{k}:{v}" for k, v in sorted(clipped_at.items()))


def adjustment_row(record: AdjustmentRecord, lead: Mapping[str, Any]) -> dict[str, Any]:
    """One row of the table: ``lead`` gives the LEAD_COLUMNS, the record the rest."""
    cfg = record.config
    row: dict[str, Any] = {name: lead.get(name) for name, _, _ in LEAD_COLUMNS}
    row |= {
        "band_metric": str(cfg.band_metric),
        "velocity_metric": str(cfg.velocity_metric),
        "input_band_error_deg": math.degrees(record.inputs.band_error_rad),
        "input_velocity_error_dps": math.degrees(record.inputs.velocity_error_rad_s),
        "input_score": record.inputs.score,
        "band_error_target_deg": math.degrees(cfg.band_error_target_rad),
        "band_error_threshold_deg": math.degrees(cfg.band_error_threshold_rad),
        "velocity_error_target_dps": math.degrees(cfg.velocity_error_target_rad_s),
        "velocity_error_threshold_dps": math.degrees(cfg.velocity_error_threshold_rad_s),
        "score_target": cfg.score_target,
        "score_threshold": cfg.score_threshold,
        "weight_band": cfg.weight_band,
        "weight_velocity": cfg.weight_velocity,
        "weight_score": cfg.weight_score,
        "direction": record.direction,
        "before_band_width_deg": record.before.band_width_deg,
        "before_speed_dps": record.before.speed_dps,
        "before_peak_scale": record.before.peak_scale,
        "clipped": record.clipped,
        "clipped_at": _clipped_text(record.clipped_at),
        "record_version": record.version,
        "record_json": record.model_dump_json(),
    }
    for column, path in _OUTPUTS.items():
        value: Any = record
        for part in path.split("."):
            value = getattr(value, part)
        row[column] = value
    return {name: row[name] for name in _NAMES}


@dataclass
class RowCheck:
    """One re-computed row: which task, and every value that differs (empty: it matches)."""

    task_id: str
    mismatches: dict[str, tuple[Any, Any]] = field(default_factory=dict)

    @property
    def matches(self) -> bool:
        return not self.mismatches


def _number(row: Mapping[str, str], name: str) -> float:
    text = (row.get(name) or "").strip()
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"column {name}: not a number: {text!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"column {name}: must be finite, got {text!r}")
    return value


def check_row(row: Mapping[str, str]) -> RowCheck:
    """Re-compute one CSV row's step from its columns and compare (ValueError: unreadable).

    The record JSON gives what has no column (gains, bounds); the columns give
    the inputs, targets, thresholds, weights and the difficulty before, so an
    edited column is used, not ignored. Every computed column and the record's
    own stored values are compared with the re-computation, and the input
    columns with the record (``column: (column value, record value)``, in the
    record's units), so a changed value anywhere is reported.
    """
    task_id = (row.get("task_id") or "").strip() or "?"
    text = row.get("record_json") or ""
    try:
        stored = AdjustmentRecord.model_validate_json(text)
    except ValidationError as exc:
        first = exc.errors()[0]
        loc = ".".join(str(p) for p in first["loc"]) or "record_json"
        raise ValueError(f"task {task_id}: record_json {loc}: {first['msg']}") from None
    data = stored.model_dump(mode="python")
    check = RowCheck(task_id)
    for column, (part, key), value in (
        *((c, where, math.radians(_number(row, c))) for c, where in _DEG_INPUTS.items()),
        *((c, where, _number(row, c)) for c, where in _PLAIN_INPUTS.items()),
    ):
        # A column that disagrees with the record is reported even when, saturated,
        # it would give the same step.
        if not math.isclose(value, data[part][key], rel_tol=REL_TOL, abs_tol=ABS_TOL):
            check.mismatches[column] = (value, data[part][key])
        data[part][key] = value
    try:
        from_columns = AdjustmentRecord.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        loc = ".".join(str(p) for p in first["loc"])
        raise ValueError(f"task {task_id}: {loc}: {first['msg']}") from None
    again = recompute(from_columns)
    # The record as stored, against its re-computation from the columns' inputs.
    for path, (a, b) in mismatches(stored, again).items():
        check.mismatches[f"record_json.{path}"] = (a, b)
    # Each computed column, against the re-computation.
    for column, path in _OUTPUTS.items():
        result: Any = again
        for part in path.split("."):
            result = getattr(result, part)
        shown = _number(row, column)
        if not math.isclose(shown, float(result), rel_tol=REL_TOL, abs_tol=ABS_TOL):
            check.mismatches[column] = (shown, float(result))
    for column, expected in (
        ("direction", again.direction),
        ("clipped_at", _clipped_text(again.clipped_at)),
        ("clipped", str(again.clipped)),
    ):
        shown_text = (row.get(column) or "").strip()
        if shown_text != expected:
            check.mismatches[column] = (shown_text, expected)
    return check


def loads_rows(text: str) -> list[dict[str, str]]:
    """The rows of an adjustments.csv text (its header checked: ValueError if not one)."""
    reader = csv.DictReader(io.StringIO(text))
    missing = [
        n for n in ("task_id", "record_json", *_OUTPUTS) if n not in (reader.fieldnames or ())
    ]
    if missing:
        raise ValueError(f"not an adjustments table: missing column(s) {', '.join(missing)}")
    return [dict(r) for r in reader]
