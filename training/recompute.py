"""Re-compute a stored adaptation step and say where it differs (SPEC §8).

An :class:`~training.adjustment.AdjustmentRecord` carries everything its step
was computed from (inputs, config, bounds, the difficulty before). Running
:func:`~training.adaptation.adapt` on those again must give the same
indicators, contributions, Δk, difficulty after and clipped limits: the
backend refuses an upload whose record does not (a gateway bug or a damaged
file), and ``python -m training adapt`` checks an export the same way.
"""

from __future__ import annotations

import math

from .adaptation import adapt
from .adjustment import AdjustmentRecord

__all__ = ["ABS_TOL", "REL_TOL", "mismatches", "recompute"]

#: Same code, same inputs: the floats agree to the last bit in practice; the
#: tolerance absorbs a degree↔radian round trip through a CSV export.
REL_TOL = 1e-9
ABS_TOL = 1e-12

#: The computed fields of a record (dotted paths), in the order a report lists them.
COMPUTED_FIELDS: tuple[str, ...] = (
    "indicators.band_error",
    "indicators.velocity_error",
    "indicators.score_deficit",
    "contributions.band_error",
    "contributions.velocity_error",
    "contributions.score_deficit",
    "delta_k",
    "after.band_width_deg",
    "after.speed_dps",
    "after.peak_scale",
)


def recompute(record: AdjustmentRecord) -> AdjustmentRecord:
    """The step again, from the record's own inputs, config, bounds and before."""
    return adapt(record.inputs, record.before, record.config, record.bounds)


def _get(record: AdjustmentRecord, path: str) -> float:
    value: object = record
    for part in path.split("."):
        value = getattr(value, part)
    assert isinstance(value, float | int)
    return float(value)


def mismatches(
    stored: AdjustmentRecord, recomputed: AdjustmentRecord
) -> dict[str, tuple[object, object]]:
    """Field path → (stored, recomputed) for every computed field that differs."""
    out: dict[str, tuple[object, object]] = {}
    for path in COMPUTED_FIELDS:
        a, b = _get(stored, path), _get(recomputed, path)
        if not math.isclose(a, b, rel_tol=REL_TOL, abs_tol=ABS_TOL):
            out[path] = (a, b)
    if dict(stored.clipped_at) != dict(recomputed.clipped_at):
        out["clipped_at"] = (dict(stored.clipped_at), dict(recomputed.clipped_at))
    return out
