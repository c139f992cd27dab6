"""Adaptive difficulty across one session's tasks: which difficulty each task runs at (SPEC §8).

:mod:`training.adaptation` computes one step (indicators → Δk → the next
difficulty); this module applies the steps along a protocol run, with the
rules the protocol adds (docs/metrics.md "Adaptive difficulty", all "our
choice" where SPEC and [MIAO] are silent):

* **Start.** An adaptive phase starts from the difficulty given for its name
  (the last session's reached difficulty, which the backend hands over), clipped
  into the phase's bounds; without one, from its first task as written (d and v
  of ``tasks[0]``, peak scale 1), clipped likewise.
* **Practice runs** run at the start difficulty and never adapt: they are
  familiarisation, their score is shown but not acted on.
* **Retries.** An attempt that will be repeated (score below the phase's retry
  score, attempts left) makes no adjustment: the retry runs at the difficulty
  of the failed attempt. So does an attempt cut short (fault, pause) or one
  that could not be scored.
* **First and last task share one reference** (SPEC §5): the last task of an
  adaptive phase with more than one task re-runs the first task's difficulty,
  so last − first (the training effect of a phase, SPEC §7) compares like
  with like. It makes no adjustment (its metrics were measured at the start
  difficulty, not where the adaptation had got to): the difficulty the phase
  *reached* is the one the adjustment before it computed, and that is what
  the next session starts from.

Everything here is pure and fast (a few microseconds per task); the gateway
calls it between tasks, never on the 1 kHz tick thread.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from .adaptation import (
    PATIENT_MESSAGES,
    AdjustmentRecord,
    Difficulty,
    DifficultyBounds,
    DifficultyDirection,
    IndicatorInputs,
    RangeOfMotion,
    RomSource,
    SubjectLimits,
    adapt,
    apply_difficulty,
    difficulty_direction,
    explain,
    patient_message,
)
from .envelope import Envelope
from .metrics import TaskMetrics
from .protocol import Step, StepKind
from .schemas import PhaseSpec, ProtocolSpec, TaskParameters

__all__ = [
    "DifficultyChange",
    "Progression",
    "adaptive_violations",
    "clip_difficulty",
    "limits_from_envelope",
]


def clip_difficulty(difficulty: Difficulty, bounds: DifficultyBounds) -> Difficulty:
    """``difficulty`` with every parameter held inside ``bounds`` (inclusive)."""
    return Difficulty(
        band_width_deg=min(
            max(difficulty.band_width_deg, bounds.band_width_min_deg), bounds.band_width_max_deg
        ),
        speed_dps=min(max(difficulty.speed_dps, bounds.speed_min_dps), bounds.speed_max_dps),
        peak_scale=min(max(difficulty.peak_scale, bounds.peak_scale_min), bounds.peak_scale_max),
    )


def limits_from_envelope(envelope: Envelope) -> SubjectLimits:
    """The subject limits adaptation keeps a task inside: the session's position limits.

    The gateway's envelope is the session's limits ∩ the subject's range of
    motion ∩ the rig's (the backend intersects the first two), so it plays
    the range of motion of :class:`~training.adaptation.SubjectLimits`.
    """
    rad = envelope.to_rad()

    def clamp(x: float) -> float:  # RangeOfMotion's domain; no rig turns further
        return min(max(x, -math.pi), math.pi)

    return SubjectLimits(
        rom=RangeOfMotion(
            theta_1_min_rad=clamp(rad["theta_1_min_rad"]),
            theta_1_max_rad=clamp(rad["theta_1_max_rad"]),
            theta_2_min_rad=clamp(rad["theta_2_min_rad"]),
            theta_2_max_rad=clamp(rad["theta_2_max_rad"]),
            source=RomSource.THERAPIST,
        )
    )


def adaptive_violations(spec: ProtocolSpec, limits: SubjectLimits) -> dict[str, str]:
    """Field path → why an adaptive phase's bounds cannot run inside ``limits``.

    Checked before any motion (issue 16: "an adaptive phase whose bounds would
    put peaks outside the subject's range of motion → a clear error naming the
    field"). For every task of an adaptive phase: each nominal peak scaled by
    ``peak_scale_max``, plus half the widest band, must lie inside the range
    both terminals share; and the task must be realisable (its base inside the
    range, room for motion in the task window) at the bounds' corners.
    Empty: every difficulty the bounds allow fits.
    """
    lo_rad, hi_rad = limits.rom.common_rad
    lo, hi = math.degrees(lo_rad), math.degrees(hi_rad)
    fields: dict[str, str] = {}
    for p, phase in enumerate(spec.phases):
        if phase.adaptive is None:
            continue
        b = phase.adaptive.bounds
        where = f"phases.{p}.adaptive.bounds"
        half = 0.5 * b.band_width_max_deg
        for t, task in enumerate(phase.tasks):
            base = task.base_angle_deg
            for j, peak in enumerate(task.peaks_deg):
                top = base + b.peak_scale_max * (peak - base)
                if top + half > hi or top - half < lo:
                    fields.setdefault(
                        f"{where}.peak_scale_max",
                        f"tasks.{t}.peaks_deg.{j}: {peak:g}° × peak_scale_max "
                        f"{b.peak_scale_max:g} = {top:.1f}° ± half the widest band "
                        f"({half:g}°) leaves the position limits [{lo:.1f}, {hi:.1f}]°",
                    )
            for band, scale in (
                (b.band_width_max_deg, b.peak_scale_max),
                (b.band_width_max_deg, b.peak_scale_min),
                (b.band_width_min_deg, b.peak_scale_min),
            ):
                corner = Difficulty(
                    band_width_deg=band, speed_dps=b.speed_min_dps, peak_scale=scale
                )
                try:
                    apply_difficulty(task, corner, limits)
                except ValueError as exc:
                    fields.setdefault(
                        f"{where}.band_width_max_deg",
                        f"tasks.{t} at band {band:g}° and peak scale {scale:g}: {exc}",
                    )
    return fields


@dataclass(frozen=True)
class DifficultyChange:
    """What the next task will run at, and why: for the console and the training view."""

    phase_index: int
    task_index: int  # the next task's, 0-based in its phase
    difficulty: Difficulty
    previous: Difficulty
    direction: DifficultyDirection
    reason: str  # the therapist's words
    patient_message: str  # calm, plain, no numbers
    adjustment: AdjustmentRecord  # the step computed from the finished task


@dataclass
class _PhaseState:
    start: Difficulty
    current: Difficulty  # where the adaptation has got to (the next task's, but the last)


class Progression:
    """The difficulty of every task of one run of ``spec`` (see the module's rules).

    ``limits``: where the realised peaks must stay (the session's position
    limits, :func:`limits_from_envelope`); None holds nothing. ``start``: phase
    name → start difficulty, clipped into that phase's bounds.
    """

    def __init__(
        self,
        spec: ProtocolSpec,
        limits: SubjectLimits | None = None,
        start: Mapping[str, Difficulty] | None = None,
    ) -> None:
        self.spec = spec
        self.limits = limits
        self._state: dict[int, _PhaseState] = {}
        for p, phase in enumerate(spec.phases):
            if phase.adaptive is None:
                continue
            given = (start or {}).get(phase.name)
            first = given if given is not None else Difficulty.from_task(phase.tasks[0])
            d0 = clip_difficulty(first, phase.adaptive.bounds)
            self._state[p] = _PhaseState(start=d0, current=d0)

    def adaptive(self, phase_index: int) -> bool:
        return phase_index in self._state

    def _is_probe(self, phase: PhaseSpec, task_index: int) -> bool:
        return len(phase.tasks) > 1 and task_index == len(phase.tasks) - 1

    def difficulty_for(self, step: Step) -> Difficulty | None:
        """The difficulty ``step`` runs at (None: a phase without ``adaptive``)."""
        state = self._state.get(step.phase_index)
        if state is None:
            return None
        phase = self.spec.phases[step.phase_index]
        if step.kind is StepKind.PRACTICE or self._is_probe(phase, step.task_index or 0):
            return state.start
        return state.current

    def task_for(self, step: Step) -> tuple[TaskParameters, Difficulty | None]:
        """The task ``step`` runs — its template's, adapted — and its difficulty."""
        assert step.task is not None
        difficulty = self.difficulty_for(step)
        if difficulty is None:
            return step.task, None
        return apply_difficulty(step.task, difficulty, self.limits).task, difficulty

    def after_task(
        self, step: Step, metrics: TaskMetrics | IndicatorInputs, *, will_retry: bool
    ) -> tuple[AdjustmentRecord | None, DifficultyChange | None]:
        """One scored attempt's adjustment (None when the rules make none), and what
        the next task of the phase will run at when it differs in kind or number."""
        state = self._state.get(step.phase_index)
        if state is None or step.kind is not StepKind.TASK or will_retry:
            return None, None
        phase = self.spec.phases[step.phase_index]
        j = step.task_index or 0
        n = len(phase.tasks)
        if self._is_probe(phase, j):
            return None, None
        before = self.difficulty_for(step)
        assert before is not None and phase.adaptive is not None
        next_is_probe = self._is_probe(phase, j + 1)
        next_task = phase.tasks[j + 1] if j + 1 < n and not next_is_probe else None
        record = adapt(
            metrics,
            before,
            phase.adaptive.config,
            phase.adaptive.bounds,
            next_task=next_task,
            limits=self.limits if next_task is not None else None,
        )
        state.current = record.after
        if j + 1 >= n:
            return record, None  # a one-task phase: the step carries to the next session only
        if next_is_probe:
            direction = difficulty_direction(before, state.start)
            reason = (
                f"the last task repeats the first task's difficulty "
                f"({_describe(state.start)}) so first and last compare like with like; "
                f"the adapted difficulty ({_describe(record.after)}) carries on: "
                f"{explain(record)}"
            )
            change = DifficultyChange(
                phase_index=step.phase_index,
                task_index=j + 1,
                difficulty=state.start,
                previous=before,
                direction=direction,
                reason=reason,
                patient_message=PATIENT_MESSAGES[direction],
                adjustment=record,
            )
        else:
            change = DifficultyChange(
                phase_index=step.phase_index,
                task_index=j + 1,
                difficulty=record.after,
                previous=before,
                direction=difficulty_direction(before, record.after),
                reason=explain(record),
                patient_message=patient_message(record),
                adjustment=record,
            )
        return record, change

    def reached(self) -> dict[str, Difficulty]:
        """Phase name → the difficulty its adaptation reached (where the next session
        starts). A phase never adjusted reports its start difficulty."""
        return {self.spec.phases[p].name: s.current for p, s in self._state.items()}


def _describe(d: Difficulty) -> str:
    return f"band {d.band_width_deg:.1f}°, speed {d.speed_dps:.1f}°/s, peaks ×{d.peak_scale:.2f}"
