"""Adaptive difficulty in words (explain, patient_message) and along a run (progression)."""

from __future__ import annotations

import math

import pytest

from training.adaptation import (
    PATIENT_MESSAGES,
    AdaptationConfig,
    AdaptivePhase,
    AdjustmentRecord,
    Difficulty,
    DifficultyBounds,
    IndicatorInputs,
    IndicatorValues,
    adapt,
    difficulty_direction,
    explain,
    patient_message,
)
from training.envelope import Envelope
from training.progression import (
    Progression,
    adaptive_violations,
    clip_difficulty,
    limits_from_envelope,
)
from training.protocol import StepKind, expand_protocol, get_template
from training.schemas import ProtocolSpec


def record(
    before: Difficulty,
    after: Difficulty,
    *,
    indicators: tuple[float, float, float],
    contributions: tuple[float, float, float],
    clipped_at: dict[str, str] | None = None,
) -> AdjustmentRecord:
    """A hand-built record: explain reads only what is given here."""
    return AdjustmentRecord.model_validate(
        {
            "inputs": IndicatorInputs(band_error_rad=0.0, velocity_error_rad_s=0.0, score=90.0),
            "config": AdaptationConfig(),
            "bounds": DifficultyBounds(),
            "indicators": IndicatorValues(
                band_error=indicators[0], velocity_error=indicators[1], score_deficit=indicators[2]
            ),
            "contributions": IndicatorValues(
                band_error=contributions[0],
                velocity_error=contributions[1],
                score_deficit=contributions[2],
            ),
            "delta_k": sum(contributions),
            "before": before,
            "after": after,
            "clipped_at": clipped_at or {},
        }
    )


def test_explain_names_the_band_change_and_its_dominant_indicator() -> None:
    r = record(
        Difficulty(band_width_deg=4.0),
        Difficulty(band_width_deg=3.6),
        indicators=(-1.0, 0.0, -0.1),
        contributions=(-0.04, 0.0, -0.004),
    )
    text = explain(r)
    # The issue's own example, word for word, then the Δk.
    assert text.startswith("band narrowed from 4.0° to 3.6° because band error was below target")
    assert "score" not in text  # a tenth of the largest term is not a reason
    assert text.endswith("(Δk = −0.044)")
    assert patient_message(r) == "The next task will be a little harder."


def test_explain_names_every_dominant_indicator_and_every_moved_parameter() -> None:
    before = Difficulty(band_width_deg=4.0, speed_dps=8.0, peak_scale=1.0)
    after = Difficulty(band_width_deg=4.4, speed_dps=7.2, peak_scale=0.9)
    r = record(before, after, indicators=(0.5, 1.0, 0.75), contributions=(0.02, 0.02, 0.03))
    text = explain(r)
    assert text.startswith(
        "band widened from 4.0° to 4.4°, speed lowered from 8.0°/s to 7.2°/s and "
        "peaks lowered from ×1.00 to ×0.90 because score was below target, "
        "band error was above target and speed error was above target"
    )
    assert patient_message(r) == "The next task will be a little easier."


def test_explain_says_which_limit_held_a_parameter() -> None:
    before = Difficulty(band_width_deg=2.0, speed_dps=15.0, peak_scale=1.0)
    after = Difficulty(band_width_deg=2.0, speed_dps=16.0, peak_scale=1.2)
    r = record(
        before,
        after,
        indicators=(-1.0, -1.0, -1.0),
        contributions=(-0.04, -0.02, -0.04),
        clipped_at={"band_width_deg": "min", "speed_dps": "max", "peak_scale": "step"},
    )
    text = explain(r)
    assert "band held at its minimum 2.0°" in text
    assert "speed held at its maximum 16.0°/s" in text
    assert "peaks limited by the maximum step per task" in text
    assert "band narrowed" not in text  # it did not move


def test_explain_when_nothing_moves() -> None:
    d = Difficulty()
    on_target = record(d, d, indicators=(0.0, 0.0, 0.0), contributions=(0.0, 0.0, 0.0))
    assert explain(on_target) == "difficulty unchanged because performance was on target (Δk = 0)"
    assert patient_message(on_target) == "The next task will be the same."
    held = record(
        Difficulty(band_width_deg=10.0, speed_dps=4.0, peak_scale=0.5),
        Difficulty(band_width_deg=10.0, speed_dps=4.0, peak_scale=0.5),
        indicators=(1.0, 0.0, 0.0),
        contributions=(0.04, 0.0, 0.0),
        clipped_at={"band_width_deg": "max", "speed_dps": "min", "peak_scale": "min"},
    )
    text = explain(held)
    assert text.startswith("difficulty unchanged although band error was above target")
    assert "band held at its maximum 10.0°" in text
    assert patient_message(held) == "The next task will be the same."


def test_small_steps_get_more_decimals_never_from_x_to_x() -> None:
    r = record(
        Difficulty(band_width_deg=4.0),
        Difficulty(band_width_deg=4.0 * math.exp(-0.01)),
        indicators=(-0.25, 0.0, 0.0),
        contributions=(-0.01, 0.0, 0.0),
    )
    assert explain(r).startswith("band narrowed from 4.00° to 3.96°")


def test_direction_is_by_parameter_and_mixed_when_they_disagree() -> None:
    d = Difficulty()
    assert difficulty_direction(d, d) == "unchanged"
    assert difficulty_direction(d, Difficulty(band_width_deg=3.0)) == "harder"
    assert difficulty_direction(d, Difficulty(speed_dps=6.0)) == "easier"
    assert difficulty_direction(d, Difficulty(peak_scale=1.1)) == "harder"
    assert difficulty_direction(d, Difficulty(band_width_deg=3.0, speed_dps=6.0)) == "mixed"
    assert set(PATIENT_MESSAGES) == {"harder", "easier", "unchanged", "mixed"}
    for words in PATIENT_MESSAGES.values():
        assert not any(ch.isdigit() for ch in words)  # a patient sees no numbers


# ------------------------------------------------------------------ progression


def adaptive_spec(n_tasks: int = 4, **phase: object) -> ProtocolSpec:
    spec = get_template("adaptive-demo")
    tasks = [spec.phases[0].tasks[i % 4] for i in range(n_tasks)]
    if n_tasks > 1:
        tasks[-1] = tasks[0]
    return spec.model_copy(
        update={"phases": [spec.phases[0].model_copy(update={"tasks": tasks, **phase})]}
    )


GOOD = IndicatorInputs(band_error_rad=0.0, velocity_error_rad_s=0.0, score=100.0)
POOR = IndicatorInputs(band_error_rad=math.radians(3), velocity_error_rad_s=1.0, score=30.0)


def task_steps(spec: ProtocolSpec) -> list:
    return [s for s in expand_protocol(spec) if s.kind is StepKind.TASK]


def test_progression_adapts_between_tasks_and_the_last_task_repeats_the_first() -> None:
    spec = adaptive_spec(4)
    prog = Progression(spec)
    practice = next(s for s in expand_protocol(spec) if s.kind is StepKind.PRACTICE)
    steps = task_steps(spec)
    d0 = prog.difficulty_for(steps[0])
    assert d0 == Difficulty.from_task(spec.phases[0].tasks[0])
    assert prog.difficulty_for(practice) == d0
    # A practice run never adapts.
    assert prog.after_task(practice, GOOD, will_retry=False) == (None, None)
    seen = [d0]
    for j, step in enumerate(steps[:-1]):
        assert prog.difficulty_for(step) == seen[-1]
        rec, change = prog.after_task(step, GOOD, will_retry=False)
        assert rec is not None and change is not None and change.task_index == j + 1
        assert rec.before == seen[-1] and rec.after.band_width_deg < rec.before.band_width_deg
        seen.append(rec.after)
        if j + 1 == len(steps) - 1:
            # The last task runs the first task's difficulty; the step goes on record.
            assert change.difficulty == d0 and change.direction == "easier"
            assert "repeats the first task's difficulty" in change.reason
        else:
            assert change.difficulty == rec.after and change.direction == "harder"
    last = steps[-1]
    assert prog.difficulty_for(last) == d0
    task, difficulty = prog.task_for(last)
    assert difficulty == d0 and task == spec.phases[0].tasks[-1] == spec.phases[0].tasks[0]
    assert prog.after_task(last, POOR, will_retry=False) == (None, None)
    # The difficulty reached is the last adjustment's, not the repeated first one.
    assert prog.reached() == {"adaptive": seen[-1]}


def test_a_retry_keeps_the_difficulty_of_the_failed_attempt() -> None:
    spec = adaptive_spec(4)
    prog = Progression(spec)
    steps = task_steps(spec)
    first = prog.difficulty_for(steps[0])
    assert prog.after_task(steps[0], POOR, will_retry=True) == (None, None)
    retry = steps[0].model_copy(update={"attempt": 2})
    assert prog.difficulty_for(retry) == first
    rec, _ = prog.after_task(retry, POOR, will_retry=False)
    assert rec is not None and rec.before == first and rec.direction == "easier"


def test_start_difficulty_is_clipped_into_the_bounds_and_a_one_task_phase_still_adapts() -> None:
    spec = adaptive_spec(1)
    prog = Progression(
        spec, start={"adaptive": Difficulty(band_width_deg=50.0, speed_dps=1.0, peak_scale=1.0)}
    )
    bounds = spec.phases[0].adaptive.bounds  # type: ignore[union-attr]
    (step,) = task_steps(spec)
    assert prog.difficulty_for(step) == Difficulty(
        band_width_deg=bounds.band_width_max_deg, speed_dps=bounds.speed_min_dps, peak_scale=1.0
    )
    rec, change = prog.after_task(step, GOOD, will_retry=False)
    assert rec is not None and change is None  # nothing follows in this session
    assert prog.reached()["adaptive"] == rec.after
    assert clip_difficulty(Difficulty(peak_scale=9.0), bounds).peak_scale == bounds.peak_scale_max


def test_a_phase_without_adaptive_runs_as_written() -> None:
    spec = get_template("quick-demo")
    prog = Progression(spec)
    step = task_steps(spec)[0]
    assert prog.task_for(step) == (step.task, None)
    assert prog.after_task(step, GOOD, will_retry=False) == (None, None)
    assert prog.reached() == {}


def test_adapted_peaks_stay_inside_the_position_limits() -> None:
    spec = adaptive_spec(4)
    limits = limits_from_envelope(Envelope.symmetric_deg(-10.0, 50.0))
    assert adaptive_violations(spec, limits) == {}
    start = Difficulty(band_width_deg=10.0, peak_scale=1.2)
    prog = Progression(spec, limits, start={"adaptive": start})
    for step in task_steps(spec):
        task, _ = prog.task_for(step)
        # The widest band at the largest scale is held 3° (the task margin) inside.
        assert max(task.peaks_deg) + task.band_width_deg / 2 <= 50.0 - 3.0 + 1e-9


def test_bounds_that_put_peaks_outside_the_limits_are_named() -> None:
    spec = adaptive_spec(4, adaptive=AdaptivePhase(bounds=DifficultyBounds(peak_scale_max=1.5)))
    limits = limits_from_envelope(Envelope.symmetric_deg(-10.0, 45.0))
    bad = adaptive_violations(spec, limits)
    assert "phases.0.adaptive.bounds.peak_scale_max" in bad
    assert "leaves the position limits" in bad["phases.0.adaptive.bounds.peak_scale_max"]
    # Default bounds (scale ≤ 1.2, band ≤ 10°): the 35.5° peak reaches 42.6° + 5°.
    tight = limits_from_envelope(Envelope.symmetric_deg(-10.0, 47.0))
    assert "phases.0.adaptive.bounds.peak_scale_max" in adaptive_violations(adaptive_spec(4), tight)
    roomy = limits_from_envelope(Envelope.symmetric_deg(-10.0, 48.0))
    assert adaptive_violations(adaptive_spec(4), roomy) == {}


def test_every_adjustment_recomputes_from_its_own_record() -> None:
    spec = adaptive_spec(4)
    prog = Progression(spec)
    for step in task_steps(spec)[:-1]:
        rec, _ = prog.after_task(step, POOR, will_retry=False)
        assert rec is not None
        again = adapt(rec.inputs, rec.before, rec.config, rec.bounds)
        assert again.after == rec.after and again.delta_k == rec.delta_k


@pytest.mark.parametrize("n_tasks", [2, 3])
def test_short_phases(n_tasks: int) -> None:
    spec = adaptive_spec(n_tasks)
    prog = Progression(spec)
    steps = task_steps(spec)
    d0 = prog.difficulty_for(steps[0])
    rec, change = prog.after_task(steps[0], GOOD, will_retry=False)
    assert rec is not None and change is not None
    if n_tasks == 2:
        # The second task is the last: it repeats the first's difficulty.
        assert change.difficulty == d0 and prog.difficulty_for(steps[1]) == d0
    else:
        assert change.difficulty == rec.after == prog.difficulty_for(steps[1])
    assert prog.difficulty_for(steps[-1]) == d0
    assert prog.reached()["adaptive"] == rec.after
