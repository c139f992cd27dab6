"""Protocol model: templates, plan expansion and the retry rule (SPEC §6).

A protocol is a list of phases (:class:`~training.schemas.ProtocolSpec`).
:func:`expand_protocol` flattens it into the static plan a runner iterates:
practice runs of the phase's first task, the tasks with rests between them,
and the rest between phases. The retry-below-60 rule is dynamic (it depends
on the score): the runner asks :func:`needs_retry` after each scored task and
appends :func:`retry_steps`. Every attempt is kept.
"""

from __future__ import annotations

import math
from enum import StrEnum

from pydantic import BaseModel, ConfigDict, Field

from .difficulty import AdaptivePhase
from .reference import generate_task_set
from .schemas import ControlDirection, Mode, Pattern, PhaseSpec, ProtocolSpec, TaskParameters

__all__ = [
    "TEMPLATES",
    "Event",
    "RestReason",
    "Step",
    "StepKind",
    "expand_protocol",
    "get_template",
    "needs_retry",
    "plan_duration_s",
    "retry_steps",
    "validate_protocol",
]


class StepKind(StrEnum):
    """What a plan step is."""

    PRACTICE = "practice"
    TASK = "task"
    REST = "rest"


class RestReason(StrEnum):
    """Why a rest step exists."""

    BETWEEN_TASKS = "between-tasks"
    AFTER_PRACTICE = "after-practice"
    BETWEEN_PHASES = "between-phases"
    BEFORE_RETRY = "before-retry"


class Event(StrEnum):
    """Events the runner emits at a step's start or end (SPEC §6)."""

    BEEP = "beep"
    SHOW_SCORE = "show-score"


class Step(BaseModel):
    """One step of the flat plan. Task and practice steps carry their parameters."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    kind: StepKind
    duration_s: float = Field(ge=0)
    phase_index: int = Field(ge=0)
    phase_name: str
    mode: Mode
    direction: ControlDirection
    pattern: Pattern
    task_index: int | None = None  # 0-based within the phase (practice: 0)
    practice_index: int | None = None  # 0-based practice run
    attempt: int = 1
    task: TaskParameters | None = None
    rest_reason: RestReason | None = None
    retry_below_score: float | None = None
    max_attempts: int | None = None
    start_events: tuple[Event, ...] = ()
    end_events: tuple[Event, ...] = ()


def _events(spec: ProtocolSpec, scored: bool) -> tuple[tuple[Event, ...], tuple[Event, ...]]:
    start = (Event.BEEP,) if spec.beep_at_task_start else ()
    end: tuple[Event, ...] = (Event.BEEP,) if spec.beep_at_task_end else ()
    if scored:
        end = (*end, Event.SHOW_SCORE)
    return start, end


def expand_protocol(spec: ProtocolSpec) -> list[Step]:
    """Flatten a protocol into practice/task/rest steps (SPEC §6, [LI] §4.1.2, §4.2.2).

    Per phase: ``practice_runs`` runs of task 1 (score shown, never retried),
    a rest of ``rest_after_practice_s`` (default ``rest_s``), then the tasks
    with ``rest_s`` between them. Between phases: ``rest_before_s`` of the
    next phase, else ``rest_between_phases_s``. No rest at the very end.
    """
    steps: list[Step] = []
    start_ev, end_ev = _events(spec, scored=True)
    for p_idx, phase in enumerate(spec.phases):
        common = {
            "phase_index": p_idx,
            "phase_name": phase.name,
            "mode": phase.mode,
            "direction": phase.direction,
        }
        if p_idx > 0:
            rest = (
                phase.rest_before_s
                if phase.rest_before_s is not None
                else (spec.rest_between_phases_s)
            )
            if rest > 0:
                steps.append(
                    Step(
                        kind=StepKind.REST,
                        duration_s=rest,
                        pattern=phase.pattern_of(0),
                        rest_reason=RestReason.BETWEEN_PHASES,
                        **common,
                    )
                )
        for k in range(phase.practice_runs):
            steps.append(
                Step(
                    kind=StepKind.PRACTICE,
                    duration_s=phase.tasks[0].duration_s,
                    pattern=phase.pattern_of(0),
                    task_index=0,
                    practice_index=k,
                    task=phase.tasks[0],
                    start_events=start_ev,
                    end_events=end_ev,
                    **common,
                )
            )
            last_practice = k == phase.practice_runs - 1
            rest = phase.rest_s
            if last_practice and phase.rest_after_practice_s is not None:
                rest = phase.rest_after_practice_s
            if rest > 0:
                steps.append(
                    Step(
                        kind=StepKind.REST,
                        duration_s=rest,
                        pattern=phase.pattern_of(0),
                        rest_reason=(
                            RestReason.AFTER_PRACTICE if last_practice else RestReason.BETWEEN_TASKS
                        ),
                        **common,
                    )
                )
        for j, task in enumerate(phase.tasks):
            if j > 0 and phase.rest_s > 0:
                steps.append(
                    Step(
                        kind=StepKind.REST,
                        duration_s=phase.rest_s,
                        pattern=phase.pattern_of(j),
                        rest_reason=RestReason.BETWEEN_TASKS,
                        **common,
                    )
                )
            steps.append(
                Step(
                    kind=StepKind.TASK,
                    duration_s=task.duration_s,
                    pattern=phase.pattern_of(j),
                    task_index=j,
                    task=task,
                    retry_below_score=phase.retry_below_score,
                    max_attempts=phase.max_attempts_per_task,
                    start_events=start_ev,
                    end_events=end_ev,
                    **common,
                )
            )
    return steps


def needs_retry(score: float, phase: PhaseSpec, attempts_so_far: int = 1) -> bool:
    """True when a task scoring ``score`` must be repeated (SPEC §6, [LI] §4.1.2).

    A task below ``phase.retry_below_score`` (default 60) is repeated until it
    reaches it, at most ``phase.max_attempts_per_task`` attempts in all (our
    bound). A non-finite score is an error, never a silent pass or retry.
    """
    if not math.isfinite(score):
        raise ValueError(f"score must be finite, got {score!r}")
    if attempts_so_far < 1:
        raise ValueError(f"attempts_so_far must be at least 1, got {attempts_so_far}")
    return score < phase.retry_below_score and attempts_so_far < phase.max_attempts_per_task


def retry_steps(step: Step, rest_s: float) -> list[Step]:
    """Steps to append after a failed task attempt: a rest, then the next attempt."""
    if step.kind is not StepKind.TASK:
        raise ValueError("only task steps are retried (practice runs are not)")
    out: list[Step] = []
    if rest_s > 0:
        out.append(
            step.model_copy(
                update={
                    "kind": StepKind.REST,
                    "duration_s": rest_s,
                    "task": None,
                    "rest_reason": RestReason.BEFORE_RETRY,
                    "start_events": (),
                    "end_events": (),
                    "retry_below_score": None,
                    "max_attempts": None,
                }
            )
        )
    out.append(step.model_copy(update={"attempt": step.attempt + 1}))
    return out


def plan_duration_s(steps: list[Step]) -> float:
    """Total nominal duration of a plan (no retries), s."""
    return float(sum(s.duration_s for s in steps))


def validate_protocol(data: object) -> ProtocolSpec:
    """Validate a custom protocol (a dict or JSON string) into a ProtocolSpec.

    Raises pydantic.ValidationError (a ValueError) naming every problem.
    """
    if isinstance(data, str | bytes):
        return ProtocolSpec.model_validate_json(data)
    return ProtocolSpec.model_validate(data)


# --------------------------------------------------------------------------- templates


_BASE_70 = TaskParameters()  # 8 °/s, peaks 60/75/50, d = 4°, 70 s ([LI] §4.1.4, §4.2.2)
# 20-s tasks ([LI] §4.3.2): two periods fit at 8 °/s with ≥ 1 s dwells.
_BASE_20 = TaskParameters(peaks_deg=[20.0, 30.0], duration_s=20.0)


def _phase(
    name: str,
    mode: Mode,
    direction: ControlDirection,
    tasks: list[TaskParameters],
    pattern: Pattern = Pattern.BIMANUAL,
    **kw: object,
) -> PhaseSpec:
    return PhaseSpec.model_validate(
        {
            "name": name,
            "mode": mode,
            "direction": direction,
            "pattern": pattern,
            "tasks": tasks,
            **kw,
        }
    )


def _training_1() -> ProtocolSpec:
    """[LI] §4.1: resisted then assisted, each 3 practice + 7 × 70 s, 30 s rests."""
    tasks = generate_task_set(_BASE_70, 7, seed=1, rom_min_deg=0.0, rom_max_deg=90.0)
    lr = ControlDirection.LEFT_TO_RIGHT
    return ProtocolSpec(
        name="training-1",
        description="Motion tracking training No. 1 ([LI] §4.1): bimanual active-resisted "
        "and active-assisted, 3 practice runs, 7 × 70 s tasks, 30 s rests.",
        phases=[
            _phase("active-resisted", Mode.ACTIVE_RESISTED, lr, tasks),
            _phase("active-assisted", Mode.ACTIVE_ASSISTED, lr, tasks),
        ],
    )


def _training_2() -> ProtocolSpec:
    """[LI] §4.2: assisted, resisted, single-limb (right then left), 6 × 70 s."""
    tasks = generate_task_set(_BASE_70, 6, seed=2, rom_min_deg=0.0, rom_max_deg=90.0)
    lr, rl = ControlDirection.LEFT_TO_RIGHT, ControlDirection.RIGHT_TO_LEFT
    uni = Pattern.UNILATERAL
    return ProtocolSpec(
        name="training-2",
        description="Motion tracking training No. 2 ([LI] §4.2): bimanual active-assisted, "
        "bimanual active-resisted, single-limb (3 right + 3 left); 3 practice runs then "
        "90 s rest, 6 × 70 s tasks with 30 s rests, 90 s between phases.",
        phases=[
            _phase("active-assisted", Mode.ACTIVE_ASSISTED, lr, tasks, rest_after_practice_s=90.0),
            _phase("active-resisted", Mode.ACTIVE_RESISTED, lr, tasks, rest_after_practice_s=90.0),
            # Single-limb: the same references as the first three bimanual tasks.
            _phase(
                "single-limb-right",
                Mode.ACTIVE_ASSISTED,
                rl,
                tasks[:3],
                uni,
                rest_after_practice_s=30.0,
            ),
            _phase(
                "single-limb-left",
                Mode.ACTIVE_ASSISTED,
                lr,
                tasks[:3],
                uni,
                rest_after_practice_s=90.0,
                rest_before_s=30.0,
            ),
        ],
    )


def _training_3() -> ProtocolSpec:
    """[LI] §4.3: (resisted, assisted) × (left, right), 6 × 20 s tasks TA/TB alternating."""
    tasks = generate_task_set(_BASE_20, 6, seed=3, rom_min_deg=0.0, rom_max_deg=90.0)
    alternating = [Pattern.BIMANUAL, Pattern.UNILATERAL] * 3
    phases = []
    # Group 1 order of [LI] Table VII; the other groups are permutations of it.
    for mode, direction in (
        (Mode.ACTIVE_RESISTED, ControlDirection.LEFT_TO_RIGHT),
        (Mode.ACTIVE_ASSISTED, ControlDirection.LEFT_TO_RIGHT),
        (Mode.ACTIVE_RESISTED, ControlDirection.RIGHT_TO_LEFT),
        (Mode.ACTIVE_ASSISTED, ControlDirection.RIGHT_TO_LEFT),
    ):
        phases.append(
            _phase(
                f"{mode.value.removeprefix('active-')}-{direction.value}",
                mode,
                direction,
                tasks,
                task_patterns=alternating,
                rest_after_practice_s=50.0,
            )
        )
    return ProtocolSpec(
        name="training-3",
        description="Motion tracking training No. 3 ([LI] §4.3): 4 patterns (bimanual / "
        "unilateral × assisted / resisted) × 2 directions as 4 phases of 6 × 20 s tasks "
        "alternating bimanual (TA) and unilateral (TB); 3 practice runs, 50 s rest, 30 s "
        "rests between tasks.",
        phases=phases,
    )


def _quick_demo() -> ProtocolSpec:
    """2 tasks × 20 s, 5 s rests, 1 practice run (demos and tests)."""
    return ProtocolSpec(
        name="quick-demo",
        description="Quick demo: 1 practice run, 2 × 20 s tasks, 5 s rests.",
        phases=[
            _phase(
                "demo",
                Mode.ACTIVE_ASSISTED,
                ControlDirection.LEFT_TO_RIGHT,
                [_BASE_20, _BASE_20],
                practice_runs=1,
                rest_s=5.0,
            )
        ],
        rest_between_phases_s=5.0,
    )


def _adaptive_demo() -> ProtocolSpec:
    """1 practice run, 4 × 20 s tasks that adapt (SPEC §8), 5 s rests (demos and tests).

    Four tasks so the adaptation shows inside one session: tasks 1–3 adapt
    from one to the next, task 4 repeats task 1's reference and difficulty
    (SPEC §5's first/last rule, docs/metrics.md "Adaptive difficulty").
    """
    tasks = generate_task_set(_BASE_20, 4, seed=4, rom_min_deg=0.0, rom_max_deg=90.0)
    return ProtocolSpec(
        name="adaptive-demo",
        description="Adaptive demo: 1 practice run, 4 × 20 s tasks whose band, speed and "
        "peaks adapt to the subject within default bounds, 5 s rests.",
        phases=[
            _phase(
                "adaptive",
                Mode.ACTIVE_ASSISTED,
                ControlDirection.LEFT_TO_RIGHT,
                tasks,
                practice_runs=1,
                rest_s=5.0,
                adaptive=AdaptivePhase(),
            )
        ],
        rest_between_phases_s=5.0,
    )


TEMPLATES: dict[str, ProtocolSpec] = {
    "adaptive-demo": _adaptive_demo(),
    "training-1": _training_1(),
    "training-2": _training_2(),
    "training-3": _training_3(),
    "quick-demo": _quick_demo(),
}


def get_template(name: str) -> ProtocolSpec:
    """Built-in protocol by name: adaptive-demo, training-1, training-2, training-3, quick-demo."""
    try:
        return TEMPLATES[name]
    except KeyError:
        raise ValueError(
            f"unknown protocol template {name!r}; known: {', '.join(sorted(TEMPLATES))}"
        ) from None
