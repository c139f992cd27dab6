"""The adapted difficulty and its therapist bounds: data only (SPEC §8, [MIAO] §II.C–D).

These models cross process boundaries (a protocol's adaptive phases, the
difficulty a task ran at, uploaded with it), so they live apart from the
equations in :mod:`training.adaptation`, which re-exports them, and import
nothing but pydantic. Degrees and °/s as :class:`~training.schemas.TaskParameters`.
"""

from __future__ import annotations

import math
from enum import StrEnum
from typing import TYPE_CHECKING, Literal, Self

from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator, model_validator

if TYPE_CHECKING:  # schemas imports this module at run time (PhaseSpec.adaptive)
    from .schemas import TaskParameters

__all__ = [
    "AdaptationConfig",
    "AdaptivePhase",
    "BandErrorMetric",
    "ClipSide",
    "Difficulty",
    "DifficultyBounds",
    "DifficultyDirection",
    "VelocityErrorMetric",
]

#: Which limit held a parameter: a therapist bound, or the maximum step per task.
ClipSide = Literal["min", "max", "step"]

#: How a task's difficulty changed from one task to the next, parameter by
#: parameter (training.adaptation.difficulty_direction; a websocket field too).
DifficultyDirection = Literal["harder", "easier", "unchanged", "mixed"]

_STRICT = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class BandErrorMetric(StrEnum):
    """Which SPEC §7 band metric feeds the position indicator (e_q's place)."""

    THETA_BAR = "theta_bar"  # mean band error θ̄, [LI] Eq. 23 (a mean, as [MIAO] Eq. 8)
    THETA_SD = "theta_sd"  # band RMS error θ_SD, [LI] Eq. 24


class VelocityErrorMetric(StrEnum):
    """Which SPEC §7 velocity metric feeds the second indicator (e_θ's place)."""

    OMEGA_SD = "omega_sd"  # velocity RMS error ω_SD, [LI] Eq. 25
    OMEGA_MD = "omega_md"  # mean |ω_ref − ω_s|, [LI] Eq. 28 (a mean, as [MIAO] Eq. 10)


class AdaptationConfig(BaseModel):
    """Targets, thresholds, weights and gains of the adaptation (SPEC §8).

    Thresholds play [MIAO]'s Q_thr, Θ_thr, T_thr (Eq. 12–14); targets play
    t_d (Eq. 11) for every indicator; weights are ω_q, ω_θ, ω_t (Eq. 15),
    all ≥ 0 here so worse performance always eases the next task. Gains turn
    Δk into each parameter's log-step: d·e^(g_d·Δk), v·e^(−g_v·Δk),
    s·e^(−g_s·Δk); a gain of 0 holds that parameter. Defaults: docs/metrics.md.
    """

    model_config = _STRICT

    band_metric: BandErrorMetric = BandErrorMetric.THETA_BAR
    band_error_target_rad: float = Field(
        math.radians(0.25), ge=0, description="band error at which e'_band = 0, rad"
    )
    band_error_threshold_rad: float = Field(
        math.radians(1.0), gt=0, description="band error deviation counted as one full step, rad"
    )
    velocity_metric: VelocityErrorMetric = VelocityErrorMetric.OMEGA_SD
    velocity_error_target_rad_s: float = Field(
        math.radians(3.6), ge=0, description="velocity error at which e'_vel = 0, rad/s"
    )
    velocity_error_threshold_rad_s: float = Field(
        math.radians(3.6), gt=0, description="velocity error deviation of one full step, rad/s"
    )
    score_target: float = Field(80.0, ge=0, le=100, description="score S* at which e'_score = 0")
    score_threshold: float = Field(
        20.0, gt=0, le=100, description="score deficit of one full step, points"
    )
    weight_band: float = Field(0.04, ge=0, le=1, description="ω for the band indicator")
    weight_velocity: float = Field(0.02, ge=0, le=1, description="ω for the velocity indicator")
    weight_score: float = Field(0.04, ge=0, le=1, description="ω for the score indicator")
    gain_band_width: float = Field(1.0, ge=0, le=10, description="g_d: ln(d'/d) = g_d·Δk")
    gain_speed: float = Field(1.0, ge=0, le=10, description="g_v: ln(v'/v) = −g_v·Δk")
    gain_peak_scale: float = Field(1.0, ge=0, le=10, description="g_s: ln(s'/s) = −g_s·Δk")

    @property
    def weights(self) -> tuple[float, float, float]:
        """(ω_band, ω_velocity, ω_score), the order of :class:`IndicatorValues`."""
        return (self.weight_band, self.weight_velocity, self.weight_score)


def _check_above_min(cls_name: str, value: float, info: ValidationInfo) -> float:
    """Field validator body: ``*_max*`` must be above its ``*_min*`` sibling."""
    name = info.field_name
    assert name is not None
    lo_name = name.replace("_max", "_min")
    lo = info.data.get(lo_name)
    if lo is not None and not lo < value:
        raise ValueError(f"{cls_name}.{name}={value:g} must be above {lo_name}={lo:g}")
    return value


class DifficultyBounds(BaseModel):
    """Therapist-set bounds on the adapted parameters (SPEC §8).

    Degrees and °/s, as :class:`~training.schemas.TaskParameters`. Each
    minimum must lie below its maximum (checked on defaults too, so raising
    only a minimum above the default maximum is an error on the maximum); all
    are positive, and so is each maximum step per task (issue 16). The peak
    scale multiplies the nominal task's amplitudes (peak − base angle).
    """

    model_config = _STRICT

    band_width_min_deg: float = Field(2.0, gt=0, description="narrowest band d, deg")
    band_width_max_deg: float = Field(
        10.0, gt=0, validate_default=True, description="widest band d, deg"
    )
    speed_min_dps: float = Field(4.0, gt=0, description="slowest ramp speed v, deg/s")
    speed_max_dps: float = Field(
        16.0, gt=0, validate_default=True, description="fastest ramp speed v, deg/s"
    )
    peak_scale_min: float = Field(0.5, gt=0, description="smallest amplitude scale")
    peak_scale_max: float = Field(
        1.2, gt=0, validate_default=True, description="largest amplitude scale"
    )

    band_width_max_step_deg: float = Field(
        1.0, gt=0, description="largest change of d from one task to the next, deg"
    )
    speed_max_step_dps: float = Field(
        2.0, gt=0, description="largest change of v from one task to the next, deg/s"
    )
    peak_scale_max_step: float = Field(
        0.2, gt=0, description="largest change of the amplitude scale from one task to the next"
    )

    @field_validator("band_width_max_deg", "speed_max_dps", "peak_scale_max")
    @classmethod
    def _above_min(cls, value: float, info: ValidationInfo) -> float:
        return _check_above_min(cls.__name__, value, info)


class Difficulty(BaseModel):
    """The adapted difficulty of a task: band d, speed v, peak scale s (SPEC §5, §8).

    d and v in the units of :class:`~training.schemas.TaskParameters`
    (deg, deg/s); s is dimensionless (1 = the nominal peaks).
    """

    # Always serialised whole: generated TypeScript types read every field as present.
    model_config = ConfigDict(
        extra="forbid",
        frozen=True,
        allow_inf_nan=False,
        json_schema_serialization_defaults_required=True,
    )

    band_width_deg: float = Field(4.0, gt=0, description="band width d, deg")
    speed_dps: float = Field(8.0, gt=0, description="ramp speed v, deg/s")
    peak_scale: float = Field(1.0, gt=0, description="amplitude scale s of the nominal peaks")

    @classmethod
    def from_task(cls, task: TaskParameters, peak_scale: float = 1.0) -> Difficulty:
        """The difficulty a task already has (its d and v; scale 1 unless given)."""
        return cls(
            band_width_deg=task.band_width_deg, speed_dps=task.speed_dps, peak_scale=peak_scale
        )

    def within(self, bounds: DifficultyBounds) -> bool:
        """True when every parameter lies inside ``bounds`` (inclusive)."""
        return (
            bounds.band_width_min_deg <= self.band_width_deg <= bounds.band_width_max_deg
            and bounds.speed_min_dps <= self.speed_dps <= bounds.speed_max_dps
            and bounds.peak_scale_min <= self.peak_scale <= bounds.peak_scale_max
        )


class AdaptivePhase(BaseModel):
    """A phase's adaptive settings: the therapist's bounds and the law's tuning (SPEC §8).

    Set on :class:`~training.schemas.PhaseSpec` as ``adaptive``; a phase
    without it keeps the difficulty its template fixed.
    """

    model_config = _STRICT

    bounds: DifficultyBounds = Field(default_factory=lambda: DifficultyBounds())
    config: AdaptationConfig = Field(default_factory=lambda: AdaptationConfig())

    @model_validator(mode="after")
    def _finite(self) -> Self:
        # allow_inf_nan=False already refuses inf/NaN; this keeps math imported for the reader.
        assert all(math.isfinite(v) for v in self.config.weights)
        return self
