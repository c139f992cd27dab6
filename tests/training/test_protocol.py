"""Protocol model, templates and the retry rule (SPEC §6)."""

from __future__ import annotations

import json

import pytest
from pydantic import ValidationError

from training.protocol import (
    TEMPLATES,
    Event,
    RestReason,
    StepKind,
    expand_protocol,
    get_template,
    needs_retry,
    plan_duration_s,
    retry_steps,
    validate_protocol,
)
from training.schemas import Mode, Pattern, PhaseSpec, ProtocolSpec


def test_template_names() -> None:
    assert set(TEMPLATES) == {
        "training-1",
        "training-2",
        "training-3",
        "quick-demo",
        "adaptive-demo",
    }
    with pytest.raises(ValueError, match="unknown protocol template"):
        get_template("nope")


def test_training_1_matches_paper() -> None:
    spec = get_template("training-1")
    assert [p.mode for p in spec.phases] == [Mode.ACTIVE_RESISTED, Mode.ACTIVE_ASSISTED]
    for phase in spec.phases:
        assert phase.practice_runs == 3
        assert len(phase.tasks) == 7
        assert all(t.duration_s == 70.0 and t.speed_dps == 8.0 for t in phase.tasks)
        assert phase.rest_s == 30.0
        assert phase.retry_below_score == 60.0
        assert phase.tasks[0] == phase.tasks[-1]
        assert all(t.within_rom(0.0, 90.0) for t in phase.tasks)
    assert spec.rest_between_phases_s == 90.0


def test_training_2_and_3_shapes() -> None:
    t2 = get_template("training-2")
    assert [p.mode for p in t2.phases[:2]] == [Mode.ACTIVE_ASSISTED, Mode.ACTIVE_RESISTED]
    assert [len(p.tasks) for p in t2.phases] == [6, 6, 3, 3]
    assert all(p.pattern == Pattern.UNILATERAL for p in t2.phases[2:])
    assert t2.phases[0].rest_after_practice_s == 90.0
    t3 = get_template("training-3")
    assert len(t3.phases) == 4
    for p in t3.phases:
        assert len(p.tasks) == 6 and all(t.duration_s == 20.0 for t in p.tasks)
        assert [p.pattern_of(i) for i in range(6)] == [Pattern.BIMANUAL, Pattern.UNILATERAL] * 3
        assert p.rest_s == 30.0
    assert {(p.mode, p.direction) for p in t3.phases} == {
        (m, d)
        for m in (Mode.ACTIVE_ASSISTED, Mode.ACTIVE_RESISTED)
        for d in ("left-to-right", "right-to-left")
    }


def test_quick_demo_plan() -> None:
    steps = expand_protocol(get_template("quick-demo"))
    kinds = [s.kind for s in steps]
    assert kinds == [StepKind.PRACTICE, StepKind.REST, StepKind.TASK, StepKind.REST, StepKind.TASK]
    assert [s.duration_s for s in steps] == [20.0, 5.0, 20.0, 5.0, 20.0]
    task = steps[2]
    assert task.task is not None and task.task_index == 0 and task.attempt == 1
    assert task.start_events == (Event.BEEP,)
    assert task.end_events == (Event.BEEP, Event.SHOW_SCORE)
    assert steps[1].rest_reason == RestReason.AFTER_PRACTICE
    assert plan_duration_s(steps) == 70.0


def test_training_1_plan_counts_and_phase_rest() -> None:
    steps = expand_protocol(get_template("training-1"))
    assert sum(s.kind == StepKind.TASK for s in steps) == 14
    assert sum(s.kind == StepKind.PRACTICE for s in steps) == 6
    between = [s for s in steps if s.rest_reason == RestReason.BETWEEN_PHASES]
    assert len(between) == 1 and between[0].duration_s == 90.0
    assert steps[-1].kind == StepKind.TASK  # no rest at the very end
    # practice runs use task 1 of the phase
    practice = [s for s in steps if s.kind == StepKind.PRACTICE]
    assert all(
        s.task == get_template("training-1").phases[s.phase_index].tasks[0] for s in practice
    )


def test_retry_rule() -> None:
    phase = get_template("quick-demo").phases[0]
    assert needs_retry(59.9, phase)
    assert not needs_retry(60.0, phase)
    assert not needs_retry(100.0, phase)
    assert needs_retry(10.0, phase, attempts_so_far=4)
    assert not needs_retry(10.0, phase, attempts_so_far=5)  # bounded at 5 attempts
    with pytest.raises(ValueError, match="finite"):
        needs_retry(float("nan"), phase)


def test_retry_steps() -> None:
    steps = expand_protocol(get_template("quick-demo"))
    task = steps[2]
    extra = retry_steps(task, rest_s=5.0)
    assert [s.kind for s in extra] == [StepKind.REST, StepKind.TASK]
    assert extra[0].rest_reason == RestReason.BEFORE_RETRY and extra[0].task is None
    assert extra[1].attempt == 2 and extra[1].task == task.task
    with pytest.raises(ValueError):
        retry_steps(steps[0], rest_s=5.0)


def test_templates_round_trip_json() -> None:
    for spec in TEMPLATES.values():
        again = validate_protocol(spec.model_dump_json())
        assert again == spec
        json.dumps([s.model_dump(mode="json") for s in expand_protocol(spec)])


def test_custom_protocol_validation() -> None:
    good = {
        "name": "mine",
        "phases": [
            {
                "name": "p1",
                "mode": "active-resisted",
                "direction": "right-to-left",
                "pattern": "unilateral",
                "practice_runs": 1,
                "tasks": [{"peaks_deg": [30.0], "duration_s": 20.0}],
                "rest_s": 10,
            }
        ],
        "beep_at_task_start": False,
        "beep_at_task_end": True,
    }
    spec = validate_protocol(good)
    steps = expand_protocol(spec)
    assert steps[0].start_events == ()
    bad_cases = [
        ({**good, "phases": []}, "phases"),
        ({**good, "extra": 1}, "extra"),
        ({**good, "phases": [{**good["phases"][0], "mode": "flying"}]}, "mode"),
        ({**good, "phases": [{**good["phases"][0], "tasks": []}]}, "tasks"),
        ({**good, "phases": [{**good["phases"][0], "retry_below_score": 120}]}, "retry"),
        ({**good, "phases": [{**good["phases"][0], "max_attempts_per_task": 0}]}, "max_attempts"),
        (
            {
                **good,
                "phases": [
                    {**good["phases"][0], "tasks": [{"peaks_deg": [80.0], "duration_s": 10.0}]}
                ],
            },
            "too short",
        ),
        ({**good, "phases": [good["phases"][0], good["phases"][0]]}, "unique"),
        (
            {**good, "phases": [{**good["phases"][0], "task_patterns": ["bimanual"] * 2}]},
            "task_patterns",
        ),
    ]
    for data, needle in bad_cases:
        with pytest.raises(ValidationError, match=needle):
            validate_protocol(data)


def test_protocol_rom_check() -> None:
    spec = get_template("training-1")
    spec.check_rom(0.0, 100.0)
    with pytest.raises(ValueError, match="range of motion"):
        spec.check_rom(0.0, 60.0)


def test_phase_spec_is_a_value_error() -> None:
    with pytest.raises(ValueError):
        PhaseSpec.model_validate({"name": "x", "mode": "active-assisted"})
    with pytest.raises(ValueError):
        ProtocolSpec.model_validate({"name": "x", "phases": "nope"})
