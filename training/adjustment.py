"""One adaptation step as it is stored and uploaded: data only (SPEC §8).

:class:`AdjustmentRecord` travels with its task to the backend and into the
exports, so a reader can re-compute it offline; the equations that produce
it are in :mod:`training.adaptation`, which re-exports these models.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from .difficulty import AdaptationConfig, ClipSide, Difficulty, DifficultyBounds
from .schemas import TaskParameters

__all__ = ["AdjustmentRecord", "IndicatorInputs", "IndicatorValues", "RealisedTask"]

_STRICT = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class IndicatorInputs(BaseModel):
    """The three task metrics the indicators are computed from (SI)."""

    model_config = _STRICT

    band_error_rad: float = Field(ge=0, description="θ̄ or θ_SD (per the config), rad")
    velocity_error_rad_s: float = Field(ge=0, description="ω_SD or ω_MD (per the config), rad/s")
    score: float = Field(ge=0, le=100, description="task score, [LI] Eq. 22")


class IndicatorValues(BaseModel):
    """One value per indicator: normalised indicators e', or their terms ω·e' in Eq. 15."""

    model_config = _STRICT

    band_error: float
    velocity_error: float
    score_deficit: float

    def as_tuple(self) -> tuple[float, float, float]:
        return (self.band_error, self.velocity_error, self.score_deficit)


class RealisedTask(BaseModel):
    """The next task as it will run, and what shaped it."""

    model_config = _STRICT

    task: TaskParameters
    peak_scale: float = Field(gt=0, description="requested amplitude scale s")
    clamped_peaks: tuple[int, ...] = Field(
        default=(), description="0-based periods whose peak was held at the task window"
    )
    duration_shrink: float = Field(
        1.0, gt=0, le=1, description="factor on all amplitudes so the ramps fit the duration"
    )
    task_window_deg: tuple[float, float] | None = None


class AdjustmentRecord(BaseModel):
    """One adaptation step with everything needed to explain it (SPEC §8)."""

    model_config = _STRICT

    version: Literal[1] = 1
    inputs: IndicatorInputs
    config: AdaptationConfig = Field(description="metrics, targets, thresholds, weights, gains")
    bounds: DifficultyBounds
    indicators: IndicatorValues = Field(description="e' per indicator ([MIAO] Eq. 12–14)")
    contributions: IndicatorValues = Field(description="ω·e' per indicator (terms of Eq. 15)")
    delta_k: float = Field(description="Δk ([MIAO] Eq. 15); > 0 eases the next task")
    before: Difficulty
    after: Difficulty
    clipped_at: dict[str, ClipSide] = Field(
        default_factory=dict, description="parameters held at a bound: field → min/max"
    )
    next_task: RealisedTask | None = None

    @property
    def clipped(self) -> bool:
        """True when a therapist bound held at least one parameter."""
        return bool(self.clipped_at)

    @property
    def direction(self) -> Literal["easier", "harder", "unchanged"]:
        """Sign of Δk in words (the bounds may still have held the parameters)."""
        if self.delta_k > 0:
            return "easier"
        if self.delta_k < 0:
            return "harder"
        return "unchanged"
