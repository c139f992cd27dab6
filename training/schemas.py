"""Wire schemas shared by gateway and backend (pydantic v2).

These models are the contract for task parameters and protocols (SPEC §5, §6).
Units are part of every field name; the public edge is in degrees and seconds,
the science inside :mod:`training` converts to SI (rad, rad/s).

All models forbid unknown fields so that a typo in a therapist's custom
protocol is an error rather than a silently ignored setting.
"""

from __future__ import annotations

import math
from enum import StrEnum
from typing import Self

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from .difficulty import AdaptivePhase

__all__ = [
    "ControlDirection",
    "Mode",
    "Pattern",
    "PhaseSpec",
    "ProtocolSpec",
    "TaskParameters",
    "min_duration_s",
]


class Mode(StrEnum):
    """Training mode (SPEC §4, [LI] §2.3)."""

    PASSIVE_DRIVEN = "passive-driven"
    ACTIVE_ASSISTED = "active-assisted"
    ACTIVE_RESISTED = "active-resisted"


class ControlDirection(StrEnum):
    """Which limb provides the active force (SPEC §4)."""

    LEFT_TO_RIGHT = "left-to-right"
    RIGHT_TO_LEFT = "right-to-left"


class Pattern(StrEnum):
    """Bimanual, or one limb on a handle (SPEC §4, [LI] §4.3)."""

    BIMANUAL = "bimanual"
    UNILATERAL = "unilateral"


def min_duration_s(
    speed_dps: float,
    peaks_deg: list[float],
    base_angle_deg: float,
    lead_in_s: float,
    min_dwell_s: float,
) -> float:
    """Shortest task duration that fits every period with the minimum dwell.

    Each period (SPEC §5) is rise + dwell + fall + dwell, the ramps at ``speed``.
    """
    ramps = sum(2.0 * abs(p - base_angle_deg) / speed_dps for p in peaks_deg)
    return lead_in_s + ramps + 2.0 * len(peaks_deg) * min_dwell_s


class TaskParameters(BaseModel):
    """Parameters of one dynamic-trapezoid task (SPEC §5, [LI] §4.1.4).

    ``peaks_deg`` are absolute angles (one per period), reached from and
    returned to ``base_angle_deg``. ``duration_s`` includes the lead-in.
    The dwell at every reversal is chosen so the periods fill the duration
    exactly and is never shorter than ``min_dwell_s`` (our choice, SPEC §5).
    ``corner_blend_s`` > 0 replaces each corner by a constant-acceleration
    blend of that length (the paper's "transit time", our construction).
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    speed_dps: float = Field(default=8.0, gt=0, description="ramp speed v, deg/s")
    peaks_deg: list[float] = Field(
        default_factory=lambda: [60.0, 75.0, 50.0],
        min_length=1,
        description="peak angle A_j of each period, deg",
    )
    band_width_deg: float = Field(default=4.0, gt=0, description="band width d, deg")
    base_angle_deg: float = Field(default=0.0, description="base angle, deg")
    duration_s: float = Field(default=70.0, gt=0, description="task duration incl. lead-in, s")
    lead_in_s: float = Field(default=2.0, ge=0, description="time at base before the first ramp")
    min_dwell_s: float = Field(default=1.0, ge=0, description="shortest dwell at a reversal, s")
    corner_blend_s: float = Field(default=0.0, ge=0, description="corner blend length, s")

    @field_validator(
        "speed_dps",
        "band_width_deg",
        "base_angle_deg",
        "duration_s",
        "lead_in_s",
        "min_dwell_s",
        "corner_blend_s",
    )
    @classmethod
    def _finite(cls, value: float) -> float:
        if not math.isfinite(value):
            raise ValueError("must be finite")
        return value

    @field_validator("peaks_deg")
    @classmethod
    def _finite_peaks(cls, value: list[float]) -> list[float]:
        if not all(math.isfinite(p) for p in value):
            raise ValueError("peaks_deg must be finite")
        return value

    @model_validator(mode="after")
    def _check_geometry(self) -> Self:
        for j, peak in enumerate(self.peaks_deg):
            if peak == self.base_angle_deg:
                raise ValueError(f"peaks_deg[{j}] equals base_angle_deg: a period needs motion")
        need = min_duration_s(
            self.speed_dps, self.peaks_deg, self.base_angle_deg, self.lead_in_s, self.min_dwell_s
        )
        if self.duration_s < need - 1e-9:
            raise ValueError(
                f"duration_s={self.duration_s:g} too short for the periods: needs at least "
                f"{need:g} s at speed {self.speed_dps:g} deg/s with min_dwell_s="
                f"{self.min_dwell_s:g}"
            )
        if self.corner_blend_s > 0:
            shortest_ramp = min(abs(p - self.base_angle_deg) for p in self.peaks_deg)
            shortest_ramp /= self.speed_dps
            limit = min(shortest_ramp, self.dwell_s, 2.0 * self.lead_in_s)
            if self.corner_blend_s > limit + 1e-12:
                raise ValueError(
                    f"corner_blend_s={self.corner_blend_s:g} longer than the shortest "
                    f"segment allows ({limit:g} s; ramps, dwells, and twice the lead-in)"
                )
        return self

    @property
    def dwell_s(self) -> float:
        """Dwell at each reversal so the periods fill the duration (SPEC §5)."""
        ramps = sum(2.0 * abs(p - self.base_angle_deg) / self.speed_dps for p in self.peaks_deg)
        free = self.duration_s - self.lead_in_s - ramps
        return max(free / (2.0 * len(self.peaks_deg)), 0.0)

    def rom_violations(self, rom_min_deg: float, rom_max_deg: float) -> list[str]:
        """Names of angles outside the range of motion [rom_min, rom_max] (SPEC §8)."""
        bad: list[str] = []
        if not rom_min_deg < rom_max_deg:
            raise ValueError(
                f"rom_min_deg={rom_min_deg:g} must be below rom_max_deg={rom_max_deg:g}"
            )
        if not rom_min_deg <= self.base_angle_deg <= rom_max_deg:
            bad.append(f"base_angle_deg={self.base_angle_deg:g}")
        for j, peak in enumerate(self.peaks_deg):
            if not rom_min_deg <= peak <= rom_max_deg:
                bad.append(f"peaks_deg[{j}]={peak:g}")
        return bad

    def within_rom(self, rom_min_deg: float, rom_max_deg: float) -> bool:
        """True when the base angle and every peak lie inside the range of motion."""
        return not self.rom_violations(rom_min_deg, rom_max_deg)

    def check_rom(self, rom_min_deg: float, rom_max_deg: float) -> None:
        """Raise ValueError naming every angle outside the subject's range of motion."""
        bad = self.rom_violations(rom_min_deg, rom_max_deg)
        if bad:
            raise ValueError(
                f"outside the range of motion [{rom_min_deg:g}, {rom_max_deg:g}] deg: "
                + ", ".join(bad)
            )


class PhaseSpec(BaseModel):
    """One phase: mode + control direction + pattern + task list (SPEC §6).

    ``task_patterns`` optionally overrides the pattern per task (Training
    No. 3 alternates bimanual and unilateral tasks inside a phase, [LI] §4.3.2).
    ``rest_after_practice_s`` defaults to ``rest_s``; ``rest_before_s``
    overrides the protocol's rest between phases before this phase.
    ``max_attempts_per_task`` bounds the retry-below-60 rule (our choice, so a
    session cannot loop forever); every attempt is kept. ``adaptive`` makes
    the phase's difficulty follow the subject task by task within the
    therapist's bounds (SPEC §8, issue 16); without it the tasks run as written.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = Field(min_length=1)
    mode: Mode
    direction: ControlDirection
    pattern: Pattern = Pattern.BIMANUAL
    practice_runs: int = Field(default=3, ge=0)
    tasks: list[TaskParameters] = Field(min_length=1)
    rest_s: float = Field(default=30.0, ge=0)
    rest_after_practice_s: float | None = Field(default=None, ge=0)
    rest_before_s: float | None = Field(default=None, ge=0)
    retry_below_score: float = Field(default=60.0, ge=0, le=100)
    max_attempts_per_task: int = Field(default=5, ge=1)
    task_patterns: list[Pattern] | None = None
    adaptive: AdaptivePhase | None = None

    @model_validator(mode="after")
    def _check(self) -> Self:
        if self.task_patterns is not None and len(self.task_patterns) != len(self.tasks):
            raise ValueError(
                f"task_patterns has {len(self.task_patterns)} entries for {len(self.tasks)} tasks"
            )
        for name in ("rest_s", "rest_after_practice_s", "rest_before_s", "retry_below_score"):
            value = getattr(self, name)
            if value is not None and not math.isfinite(value):
                raise ValueError(f"{name} must be finite")
        return self

    def pattern_of(self, task_index: int) -> Pattern:
        """Pattern of task ``task_index`` (0-based) in this phase."""
        if self.task_patterns is not None:
            return self.task_patterns[task_index]
        return self.pattern


class ProtocolSpec(BaseModel):
    """A session protocol: a list of phases (SPEC §6)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = Field(min_length=1)
    description: str = ""
    phases: list[PhaseSpec] = Field(min_length=1)
    rest_between_phases_s: float = Field(default=90.0, ge=0)
    beep_at_task_start: bool = True
    beep_at_task_end: bool = True

    @model_validator(mode="after")
    def _check(self) -> Self:
        if not math.isfinite(self.rest_between_phases_s):
            raise ValueError("rest_between_phases_s must be finite")
        names = [p.name for p in self.phases]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"phase names must be unique: {', '.join(dupes)}")
        return self

    def check_rom(self, rom_min_deg: float, rom_max_deg: float) -> None:
        """Raise ValueError if any task of any phase leaves the range of motion."""
        problems: list[str] = []
        for phase in self.phases:
            for k, task in enumerate(phase.tasks):
                bad = task.rom_violations(rom_min_deg, rom_max_deg)
                if bad:
                    problems.append(f"{phase.name} task {k + 1}: " + ", ".join(bad))
        if problems:
            raise ValueError(
                f"outside the range of motion [{rom_min_deg:g}, {rom_max_deg:g}] deg: "
                + "; ".join(problems)
            )
