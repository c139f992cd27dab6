"""Adaptive difficulty and subject-specific range: the pure core (SPEC §8, [MIAO] §II.C–D).

After each task, three performance indicators are normalised by their
thresholds ([MIAO] Eq. 11–14) and weighted into one adjustment Δk
([MIAO] Eq. 15), which moves the next task's difficulty — band width d,
speed v and peak scale — within therapist-set bounds. Every adjustment comes
back as an :class:`AdjustmentRecord` holding its inputs, indicators, weights,
Δk, the difficulty before and after, and which bound clipped it, so a
therapist can see why the next task changed.

Mapping from [MIAO] (a planar reaching rig with an admittance controller) to
the trapezoid task (SPEC §5):

==========================  ==========================================  =========
[MIAO]                      here                                        default
==========================  ==========================================  =========
e_q  position deviation     band error: θ̄ ([LI] Eq. 23) or θ_SD (24)    θ̄
e_θ  angle deviation        velocity error: ω_SD ([LI] Eq. 25) or ω_MD   ω_SD
e_t  time deviation t − t_d score deficit S* − S ([LI] Eq. 22)           S* = 80
Δk   compliance increment   log-step of d (up), v and peak scale (down)
==========================  ==========================================  =========

Sign convention: Δk > 0 makes the next task easier (wider band, slower,
smaller peaks), as in [MIAO], where Δk adds compliance to the admittance
(Eq. 1: stiffness (K_d⁻¹ + Δk)⁻¹) and a larger position deviation raises it
(ω_q > 0). All our weights are ≥ 0, so worse performance never makes the next
task harder (our choice; [MIAO]'s ω_θ, ω_t are negative, see docs/metrics.md).

Where the paper is silent (all "our choice", configurable, documented in
docs/metrics.md "Adaptive difficulty"): every indicator has a target (like
[MIAO]'s t_d) so that performance at target leaves the difficulty unchanged;
indicators are also floored at −1 (the paper caps only above); saturation is
applied to the task aggregate, not per sample; Δk accumulates task by task
as a multiplicative (log) step on each parameter, with a per-parameter gain.

Units: SI inside (rad, rad/s, s) for everything compared with
:class:`~training.metrics.TaskMetrics` and for the range of motion; degrees
(and °/s) only where :class:`~training.schemas.TaskParameters` already uses
them — :class:`Difficulty`, :class:`DifficultyBounds` and the task window in
degrees mirror ``band_width_deg``, ``speed_dps`` and ``peaks_deg``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from enum import StrEnum
from typing import Self

import numpy as np
import numpy.typing as npt
from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator, model_validator

from .adjustment import AdjustmentRecord, IndicatorInputs, IndicatorValues, RealisedTask
from .difficulty import (
    AdaptationConfig,
    AdaptivePhase,
    BandErrorMetric,
    ClipSide,
    Difficulty,
    DifficultyBounds,
    DifficultyDirection,
    VelocityErrorMetric,
    _check_above_min,
)
from .metrics import TaskMetrics
from .schemas import TaskParameters

__all__ = [
    "DEFAULT_TASK_MARGIN_RAD",
    "PATIENT_MESSAGES",
    "AdaptationConfig",
    "AdaptivePhase",
    "AdjustmentRecord",
    "BandErrorMetric",
    "ClipSide",
    "Difficulty",
    "DifficultyBounds",
    "DifficultyDirection",
    "IndicatorInputs",
    "IndicatorValues",
    "RangeOfMotion",
    "RealisedTask",
    "RomSource",
    "SubjectLimits",
    "VelocityErrorMetric",
    "adapt",
    "apply_difficulty",
    "compute_indicators",
    "delta_k",
    "delta_k_range",
    "difficulty_direction",
    "explain",
    "fit_task_to_range",
    "indicator_inputs",
    "normalised_indicator",
    "patient_message",
    "step_difficulty",
    "subject_limits",
    "weighted_adjustment",
]

#: Clearance between a task's band edge and the subject's range of motion
#: (our choice): the trapezoid's band θ_ref ± d/2 stays this far inside the
#: range, leaving room for overshoot before the position limit trips (SPEC §3).
DEFAULT_TASK_MARGIN_RAD: float = math.radians(3.0)

_STRICT = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


# ---------------------------------------------------------------- the equations


def normalised_indicator(
    value: float, target: float, threshold: float, *, floor: float | None = -1.0
) -> float:
    """Saturated, normalised deviation e' = min(x − x*, thr)/thr ([MIAO] Eq. 11–14).

    ``floor=None`` is [MIAO]'s form exactly: Eq. 11 caps the time deviation
    t − t_d at T_thr from above only, and Eq. 12–14 divide by the threshold;
    with ``target=0`` it is Eq. 4/9 (deviations capped at the tunnel width)
    followed by Eq. 12/13. The default floor −1 also caps the deviation at
    −thr from below (our choice), so e' ∈ [−1, 1]: one excellent task cannot
    make the next one more than one full step harder.
    """
    for name, v in (("value", value), ("target", target), ("threshold", threshold)):
        if not math.isfinite(v):
            raise ValueError(f"{name} must be finite, got {v!r}")
    if not threshold > 0:
        raise ValueError(f"threshold must be positive, got {threshold!r}")
    e = min(value - target, threshold) / threshold
    if floor is not None:
        e = max(e, floor)
    return e


def weighted_adjustment(indicators: Sequence[float], weights: Sequence[float]) -> float:
    """Δk = Σ ω_i·e'_i ([MIAO] Eq. 15: Δk = ω_q e_q' + ω_θ e_θ' + ω_t e_t').

    Any finite weights (the paper's are 0.04, −0.02, −0.04); a non-finite
    input or an overflowing sum raises ValueError rather than returning inf.
    """
    if len(indicators) != len(weights):
        raise ValueError(f"{len(indicators)} indicators for {len(weights)} weights")
    total = 0.0
    for i, (e, w) in enumerate(zip(indicators, weights, strict=True)):
        if not (math.isfinite(e) and math.isfinite(w)):
            raise ValueError(f"indicator {i} ({e!r}) and weight {i} ({w!r}) must be finite")
        total += w * e
    if not math.isfinite(total):
        raise ValueError("Δk overflows: indicators or weights too large")
    return total


# ---------------------------------------------------------------- configuration


# ---------------------------------------------------------------- indicators


def indicator_inputs(
    metrics: TaskMetrics, config: AdaptationConfig | None = None
) -> IndicatorInputs:
    """Pick the band error, velocity error and score of one task per ``config``.

    Raises ValueError (a pydantic ValidationError naming the field) for a
    negative or non-finite error or a score outside [0, 100].
    """
    cfg = config if config is not None else AdaptationConfig()
    band = (
        metrics.theta_bar_rad
        if cfg.band_metric is BandErrorMetric.THETA_BAR
        else metrics.theta_sd_rad
    )
    vel = (
        metrics.omega_sd_rad_s
        if cfg.velocity_metric is VelocityErrorMetric.OMEGA_SD
        else metrics.omega_md_rad_s
    )
    return IndicatorInputs(band_error_rad=band, velocity_error_rad_s=vel, score=metrics.score)


def compute_indicators(
    inputs: IndicatorInputs | TaskMetrics, config: AdaptationConfig | None = None
) -> IndicatorValues:
    """Normalised indicators of one task ([MIAO] Eq. 11–14, floored at −1).

    e'_band = clip(x_band − x*_band, ±thr_band)/thr_band, the same for the
    velocity error, and e'_score = clip(S* − S, ±thr_S)/thr_S (the score
    deficit in e_t's place). Each is 0 at its target, 1 at one threshold worse.
    """
    cfg = config if config is not None else AdaptationConfig()
    x = inputs if isinstance(inputs, IndicatorInputs) else indicator_inputs(inputs, cfg)
    return IndicatorValues(
        band_error=normalised_indicator(
            x.band_error_rad, cfg.band_error_target_rad, cfg.band_error_threshold_rad
        ),
        velocity_error=normalised_indicator(
            x.velocity_error_rad_s,
            cfg.velocity_error_target_rad_s,
            cfg.velocity_error_threshold_rad_s,
        ),
        # deficit = S* − S: value −S against target −S*
        score_deficit=normalised_indicator(-x.score, -cfg.score_target, cfg.score_threshold),
    )


def delta_k(indicators: IndicatorValues, config: AdaptationConfig | None = None) -> float:
    """Δk of [MIAO] Eq. 15 with the config's weights; Δk > 0 eases the next task."""
    cfg = config if config is not None else AdaptationConfig()
    return weighted_adjustment(indicators.as_tuple(), cfg.weights)


def delta_k_range(config: AdaptationConfig | None = None) -> tuple[float, float]:
    """Smallest and largest Δk any task can produce under ``config``.

    Errors are ≥ 0 and the score lies in [0, 100], so e'_band ≥ −x*/thr,
    e'_score ∈ [(S* − 100)/thr, S*/thr], everything within [−1, 1].
    """
    cfg = config if config is not None else AdaptationConfig()
    lo = (
        max(-cfg.band_error_target_rad / cfg.band_error_threshold_rad, -1.0),
        max(-cfg.velocity_error_target_rad_s / cfg.velocity_error_threshold_rad_s, -1.0),
        max((cfg.score_target - 100.0) / cfg.score_threshold, -1.0),
    )
    hi = (1.0, 1.0, min(cfg.score_target / cfg.score_threshold, 1.0))
    w = cfg.weights
    return (
        sum(wi * e for wi, e in zip(w, lo, strict=True)),
        sum(wi * e for wi, e in zip(w, hi, strict=True)),
    )


# ---------------------------------------------------------------- applying Δk

# exp() argument cap: beyond it the step saturates at a bound anyway.
_MAX_LOG_STEP = 700.0


def _scaled(
    value: float, log_step: float, lo: float, hi: float, max_step: float
) -> tuple[float, ClipSide | None]:
    # value·exp(0) is exactly value, so Δk = 0 leaves an in-bounds value untouched.
    raw = value * math.exp(max(-_MAX_LOG_STEP, min(_MAX_LOG_STEP, log_step)))
    side: ClipSide | None = None
    if abs(raw - value) > max_step:
        raw = value + math.copysign(max_step, raw - value)
        side = "step"
    # The bounds win over the step: a difficulty outside tightened bounds goes straight back in.
    if raw < lo:
        return lo, "min"
    if raw > hi:
        return hi, "max"
    return raw, side


def step_difficulty(
    before: Difficulty,
    delta_k: float,
    bounds: DifficultyBounds | None = None,
    config: AdaptationConfig | None = None,
) -> tuple[Difficulty, dict[str, ClipSide]]:
    """Move the difficulty by Δk within ``bounds``; return it and the clipped fields.

    d' = clip(d·e^(g_d·Δk)), v' = clip(v·e^(−g_v·Δk)), s' = clip(s·e^(−g_s·Δk))
    (our choice: a dimensionless Δk becomes a relative step, so one number
    moves parameters in different units), each change at most the bounds'
    maximum step per task. The dict maps each field a limit held
    (``band_width_deg``, ``speed_dps``, ``peak_scale``) to ``"min"``,
    ``"max"`` or ``"step"``. A difficulty already outside tightened bounds is
    clipped back inside at once, whatever the step.
    """
    if not math.isfinite(delta_k):
        raise ValueError(f"delta_k must be finite, got {delta_k!r}")
    b = bounds if bounds is not None else DifficultyBounds()
    cfg = config if config is not None else AdaptationConfig()
    clipped: dict[str, ClipSide] = {}
    values: dict[str, float] = {}
    for name, log_step, lo, hi, max_step in (
        (
            "band_width_deg",
            cfg.gain_band_width * delta_k,
            b.band_width_min_deg,
            b.band_width_max_deg,
            b.band_width_max_step_deg,
        ),
        (
            "speed_dps",
            -cfg.gain_speed * delta_k,
            b.speed_min_dps,
            b.speed_max_dps,
            b.speed_max_step_dps,
        ),
        (
            "peak_scale",
            -cfg.gain_peak_scale * delta_k,
            b.peak_scale_min,
            b.peak_scale_max,
            b.peak_scale_max_step,
        ),
    ):
        values[name], side = _scaled(getattr(before, name), log_step, lo, hi, max_step)
        if side is not None:
            clipped[name] = side
    return Difficulty(**values), clipped


# ---------------------------------------------------------------- subject range


class RomSource(StrEnum):
    """Where a range of motion came from (SPEC §8)."""

    ASSESSMENT = "assessment"
    THERAPIST = "therapist"
    ANTHROPOMETRIC = "anthropometric"


def _trace_range(name: str, x: npt.ArrayLike) -> tuple[float, float]:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 1 or a.shape[0] == 0:
        raise ValueError(f"{name} must be a non-empty one-dimensional array, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} contains NaN or infinite samples")
    return float(np.min(a)), float(np.max(a))


class RangeOfMotion(BaseModel):
    """Per-terminal range of motion, rad, each terminal in its own frame (SPEC §1, §8).

    Terminal 1 is the left handle, terminal 2 the right; mirror-symmetric
    motion is θ1 = θ2, so a task (one reference for both) must fit both ranges.
    Angles lie in [−π, π]; each minimum below its maximum.
    """

    model_config = _STRICT

    theta_1_min_rad: float = Field(ge=-math.pi, le=math.pi, description="terminal 1 lowest angle")
    theta_1_max_rad: float = Field(ge=-math.pi, le=math.pi, description="terminal 1 highest angle")
    theta_2_min_rad: float = Field(ge=-math.pi, le=math.pi, description="terminal 2 lowest angle")
    theta_2_max_rad: float = Field(ge=-math.pi, le=math.pi, description="terminal 2 highest angle")
    source: RomSource = RomSource.THERAPIST

    @field_validator("theta_1_max_rad", "theta_2_max_rad")
    @classmethod
    def _above_min(cls, value: float, info: ValidationInfo) -> float:
        return _check_above_min(cls.__name__, value, info)

    @classmethod
    def from_degrees(
        cls,
        theta_1_min_deg: float,
        theta_1_max_deg: float,
        theta_2_min_deg: float,
        theta_2_max_deg: float,
        source: RomSource = RomSource.THERAPIST,
    ) -> RangeOfMotion:
        """Therapist entry in degrees (the backend's ``rom_left/right_*_deg``)."""
        return cls(
            theta_1_min_rad=math.radians(theta_1_min_deg),
            theta_1_max_rad=math.radians(theta_1_max_deg),
            theta_2_min_rad=math.radians(theta_2_min_deg),
            theta_2_max_rad=math.radians(theta_2_max_deg),
            source=source,
        )

    @classmethod
    def from_assessment(
        cls, theta_1_rad: npt.ArrayLike, theta_2_rad: npt.ArrayLike
    ) -> RangeOfMotion:
        """Range of motion from an assessment: min and max of each terminal's trace, rad."""
        lo1, hi1 = _trace_range("theta_1_rad", theta_1_rad)
        lo2, hi2 = _trace_range("theta_2_rad", theta_2_rad)
        return cls(
            theta_1_min_rad=lo1,
            theta_1_max_rad=hi1,
            theta_2_min_rad=lo2,
            theta_2_max_rad=hi2,
            source=RomSource.ASSESSMENT,
        )

    @property
    def common_rad(self) -> tuple[float, float]:
        """Angles both terminals can reach: (max of minima, min of maxima); may be empty."""
        return (
            max(self.theta_1_min_rad, self.theta_2_min_rad),
            min(self.theta_1_max_rad, self.theta_2_max_rad),
        )


class SubjectLimits(BaseModel):
    """Position limits and task window of one subject (SPEC §3, §8).

    The position limits (where the safety supervisor trips) are the range of
    motion itself, per terminal. The peaks — what adaptation scales — must
    keep their whole band θ_ref ± d/2 at least ``margin_rad`` inside the
    range both terminals share: every peak lies in the task window
    [common_min + margin + d/2, common_max − margin − d/2]. The base angle is
    the protocol's rest position and need only lie inside the shared range,
    as :meth:`~training.schemas.TaskParameters.check_rom` requires.
    """

    model_config = _STRICT

    rom: RangeOfMotion
    margin_rad: float = Field(DEFAULT_TASK_MARGIN_RAD, ge=0, description="band-edge clearance")

    @model_validator(mode="after")
    def _room(self) -> Self:
        lo, hi = self.rom.common_rad
        if not hi - lo > 2.0 * self.margin_rad:
            raise ValueError(
                f"no room for a task: the terminals share [{math.degrees(lo):.1f}, "
                f"{math.degrees(hi):.1f}]° and margin_rad={self.margin_rad:g} "
                f"({math.degrees(self.margin_rad):.1f}°) is needed on each side"
            )
        return self

    def position_limits_rad(self) -> dict[str, float]:
        """``theta_{1,2}_{min,max}_rad``: keyword arguments of the gateway's SafetyLimits."""
        return {
            f"theta_{k}_{b}_rad": float(getattr(self.rom, f"theta_{k}_{b}_rad"))
            for k in (1, 2)
            for b in ("min", "max")
        }

    def position_limits_deg(self) -> dict[str, float]:
        """``theta_{1,2}_{min,max}_deg``: the backend's PositionLimits fields."""
        return {
            key.replace("_rad", "_deg"): math.degrees(v)
            for key, v in self.position_limits_rad().items()
        }

    def task_window_rad(self, band_width_rad: float) -> tuple[float, float]:
        """Where the base angle and every peak of a task with band d must lie, rad.

        Raises ValueError when the band is too wide to fit the shared range.
        """
        if not (math.isfinite(band_width_rad) and band_width_rad > 0):
            raise ValueError(f"band_width_rad must be positive and finite, got {band_width_rad!r}")
        lo, hi = self.rom.common_rad
        inset = self.margin_rad + 0.5 * band_width_rad
        w_lo, w_hi = lo + inset, hi - inset
        if not w_lo < w_hi:
            raise ValueError(
                f"band {math.degrees(band_width_rad):.2f}° plus margin "
                f"{math.degrees(self.margin_rad):.1f}° each side does not fit the shared range "
                f"[{math.degrees(lo):.1f}, {math.degrees(hi):.1f}]°"
            )
        return w_lo, w_hi

    def task_window_deg(self, band_width_deg: float) -> tuple[float, float]:
        """:meth:`task_window_rad` in degrees, for :class:`TaskParameters` peaks."""
        lo, hi = self.task_window_rad(math.radians(band_width_deg))
        return math.degrees(lo), math.degrees(hi)


def subject_limits(
    rom: RangeOfMotion, margin_rad: float = DEFAULT_TASK_MARGIN_RAD
) -> SubjectLimits:
    """Position limits and task window from an assessment or therapist entry (SPEC §8)."""
    return SubjectLimits(rom=rom, margin_rad=margin_rad)


# ---------------------------------------------------------------- the next task


def _realise(
    nominal: TaskParameters,
    band_width_deg: float,
    speed_dps: float,
    peak_scale: float,
    limits: SubjectLimits | None,
) -> RealisedTask:
    base = nominal.base_angle_deg
    peaks = [base + peak_scale * (p - base) for p in nominal.peaks_deg]
    window: tuple[float, float] | None = None
    clamped: list[int] = []
    if limits is not None:
        common = tuple(math.degrees(a) for a in limits.rom.common_rad)
        if not common[0] <= base <= common[1]:
            raise ValueError(
                f"base_angle_deg={base:g} lies outside the range both terminals share "
                f"[{common[0]:.2f}, {common[1]:.2f}]°"
            )
        window = limits.task_window_deg(band_width_deg)
        lo, hi = window
        for j, p in enumerate(peaks):
            q = min(max(p, lo), hi)
            if (q - base) * (p - base) <= 0.0:
                # the window lies on the other side of the base: a held peak
                # would reverse the period or leave no motion at all
                raise ValueError(
                    f"peaks_deg[{j}]: no room for motion from base_angle_deg={base:g} towards "
                    f"{p:.2f}° inside the task window [{lo:.2f}, {hi:.2f}]°"
                )
            if q != p:
                clamped.append(j)
                peaks[j] = q
    # Keep the protocol's duration: if the ramps at v no longer fit, shrink the
    # amplitudes (the easier direction), as generate_task_set does.
    free = nominal.duration_s - nominal.lead_in_s - 2.0 * len(peaks) * nominal.min_dwell_s
    if not free > 0:
        raise ValueError("lead-in and minimum dwells leave no time for the ramps")
    ramps = sum(2.0 * abs(p - base) for p in peaks) / speed_dps
    shrink = 1.0
    if ramps > free:
        shrink = free / ramps * (1.0 - 1e-12)
        peaks = [base + shrink * (p - base) for p in peaks]
    task = TaskParameters.model_validate(
        {
            **nominal.model_dump(),
            "band_width_deg": band_width_deg,
            "speed_dps": speed_dps,
            "peaks_deg": peaks,
        }
    )
    return RealisedTask(
        task=task,
        peak_scale=peak_scale,
        clamped_peaks=tuple(clamped),
        duration_shrink=shrink,
        task_window_deg=window,
    )


def apply_difficulty(
    nominal: TaskParameters, difficulty: Difficulty, limits: SubjectLimits | None = None
) -> RealisedTask:
    """The next task: ``nominal`` with the adapted band, speed and scaled peaks.

    Peaks become base + s·(A_j − base); with ``limits`` each is held inside
    the subject's task window (the base angle must lie inside the shared
    range of motion, else ValueError).
    Duration, lead-in, dwell rule and base are the protocol's; if the ramps at
    the new speed no longer fit the duration, all amplitudes shrink by one
    factor until they do (``duration_shrink``). Both limits only ever make
    the task easier than requested, never harder.
    """
    return _realise(
        nominal, difficulty.band_width_deg, difficulty.speed_dps, difficulty.peak_scale, limits
    )


def fit_task_to_range(task: TaskParameters, limits: SubjectLimits) -> RealisedTask:
    """Hold a task's peaks inside the subject's task window, nothing else changed."""
    return _realise(task, task.band_width_deg, task.speed_dps, 1.0, limits)


# ---------------------------------------------------------------- the record


def adapt(
    metrics: TaskMetrics | IndicatorInputs,
    before: Difficulty,
    config: AdaptationConfig | None = None,
    bounds: DifficultyBounds | None = None,
    *,
    next_task: TaskParameters | None = None,
    limits: SubjectLimits | None = None,
) -> AdjustmentRecord:
    """One task's adaptation step: indicators → Δk → next difficulty (SPEC §8).

    ``metrics`` is the finished task's :class:`~training.metrics.TaskMetrics`
    (or the three inputs directly); ``before`` the difficulty it ran at. With
    ``next_task`` (the protocol's nominal next task) the record also holds the
    realised next task (:func:`apply_difficulty`), bounded by ``limits``.
    """
    cfg = config if config is not None else AdaptationConfig()
    b = bounds if bounds is not None else DifficultyBounds()
    if limits is not None and next_task is None:
        raise ValueError("limits bound the next task: pass next_task with them")
    inputs = metrics if isinstance(metrics, IndicatorInputs) else indicator_inputs(metrics, cfg)
    ind = compute_indicators(inputs, cfg)
    terms = [w * e for w, e in zip(cfg.weights, ind.as_tuple(), strict=True)]
    dk = delta_k(ind, cfg)
    after, clipped = step_difficulty(before, dk, b, cfg)
    realised = apply_difficulty(next_task, after, limits) if next_task is not None else None
    return AdjustmentRecord(
        inputs=inputs,
        config=cfg,
        bounds=b,
        indicators=ind,
        contributions=IndicatorValues(
            band_error=terms[0], velocity_error=terms[1], score_deficit=terms[2]
        ),
        delta_k=dk,
        before=before,
        after=after,
        clipped_at=clipped,
        next_task=realised,
    )


# ---------------------------------------------------------------- in words

# Field, therapist's name, unit format, and the sign of "harder" (+1: a larger value is harder).
_PARAMETERS: tuple[tuple[str, str, str, int], ...] = (
    ("band_width_deg", "band", "{:.1f}°", -1),
    ("speed_dps", "speed", "{:.1f}°/s", +1),
    ("peak_scale", "peaks", "×{:.2f}", +1),
)

_INDICATOR_WORDS: dict[str, tuple[str, str]] = {
    # indicator: (words when e' < 0, i.e. better than target; when e' > 0)
    "band_error": ("band error was below target", "band error was above target"),
    "velocity_error": ("speed error was below target", "speed error was above target"),
    "score_deficit": ("score was above target", "score was below target"),
}

#: What the patient reads (calm, plain; no numbers), per direction.
PATIENT_MESSAGES: dict[DifficultyDirection, str] = {
    "harder": "The next task will be a little harder.",
    "easier": "The next task will be a little easier.",
    "unchanged": "The next task will be the same.",
    "mixed": "The next task will be a little different.",
}

# Changes smaller than this (relative) are rounding, not a change a person notices.
_SAME_REL = 1e-9


def difficulty_direction(before: Difficulty, after: Difficulty) -> DifficultyDirection:
    """Whether ``after`` asks more or less of the subject than ``before``.

    Harder: a narrower band, a faster speed or larger peaks, and nothing
    easier; "mixed" when parameters moved both ways (possible when tightened
    bounds pull one back inside while Δk moves the others).
    """
    harder = easier = False
    for name, _, _, sign in _PARAMETERS:
        b, a = getattr(before, name), getattr(after, name)
        if abs(a - b) <= _SAME_REL * max(abs(a), abs(b)):
            continue
        if (a - b) * sign > 0:
            harder = True
        else:
            easier = True
    if harder and easier:
        return "mixed"
    if harder:
        return "harder"
    return "easier" if easier else "unchanged"


def _moved(name: str, label: str, fmt: str, sign: int, before: float, after: float) -> str:
    if name == "band_width_deg":
        verb = "narrowed" if after < before else "widened"
    else:
        verb = "raised" if after > before else "lowered"
    b_text, a_text = fmt.format(before), fmt.format(after)
    for more in ("{:.2f}", "{:.3f}"):
        if b_text != a_text:
            break
        # a small step: one more decimal, so the words never say "from 4.0° to 4.0°"
        unit = fmt.replace("{:.1f}", "{}").replace("{:.2f}", "{}")
        b_text = unit.format(more.format(before))
        a_text = unit.format(more.format(after))
    return f"{label} {verb} from {b_text} to {a_text}"


def explain(record: AdjustmentRecord) -> str:
    """The therapist's reason for one adjustment, in words (issue 16 item 3).

    E.g. "band narrowed from 4.0° to 3.6°, speed raised from 8.0°/s to 8.6°/s
    and peaks raised from ×1.00 to ×1.08 because band error was below target
    and score was above target (Δk = −0.050)". Names the dominant
    indicator(s) — the terms of Eq. 15 pushing the way Δk went, each at least
    half the largest — and says which parameter a bound or the maximum step
    per task held.
    """
    before, after = record.before, record.after
    moved: list[str] = []
    held: list[str] = []
    for name, label, fmt, sign in _PARAMETERS:
        b, a = getattr(before, name), getattr(after, name)
        side = record.clipped_at.get(name)
        if abs(a - b) > _SAME_REL * max(abs(a), abs(b)):
            moved.append(_moved(name, label, fmt, sign, b, a))
        if side == "step":
            held.append(f"{label} limited by the maximum step per task")
        elif side in ("min", "max"):
            bound = "minimum" if side == "min" else "maximum"
            held.append(f"{label} held at its {bound} {fmt.format(a)}")
    dk = record.delta_k
    if dk == 0.0:
        why = "performance was on target"
    else:
        terms = record.contributions.model_dump()
        pushing = {k: v for k, v in terms.items() if v * dk > 0}
        top = max(abs(v) for v in pushing.values()) if pushing else 0.0
        dominant = sorted(
            (k for k, v in pushing.items() if abs(v) >= 0.5 * top),
            key=lambda k: -abs(terms[k]),
        )
        indicators = record.indicators.model_dump()
        words = [_INDICATOR_WORDS[k][0 if indicators[k] < 0 else 1] for k in dominant]
        why = _join(words) if words else "of the combined indicators"
    if moved:
        text = f"{_join(moved)} because {why}"
    elif dk == 0.0:
        text = f"difficulty unchanged because {why}"
    else:
        want = "easier" if dk > 0 else "harder"
        text = f"difficulty unchanged although {why} (the next task would be {want})"
    if held:
        text += "; " + "; ".join(held)
    # a typographic minus, as in the docs
    number = "0" if dk == 0.0 else f"{dk:+.3f}".replace("-", "−")
    return f"{text} (Δk = {number})"


def _join(parts: Sequence[str]) -> str:
    if len(parts) <= 1:
        return "".join(parts)
    return ", ".join(parts[:-1]) + " and " + parts[-1]


def patient_message(record: AdjustmentRecord) -> str:
    """What the patient reads after an adjustment: calm plain words, no numbers."""
    return PATIENT_MESSAGES[difficulty_direction(record.before, record.after)]
