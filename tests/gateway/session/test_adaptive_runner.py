"""Adaptive phases on the simulator (issue 16 item 2, SPEC §8): the runner sets each task's
difficulty, keeps it for retries, repeats the first task's at the end, uploads every step,
and the gateway refuses bounds that leave the position limits before any motion."""

from __future__ import annotations

import asyncio
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from contracts.ws import DifficultyMessage, EventMessage, ProtocolError
from gateway.app import GatewayApp
from gateway.control.safety import SafetyLimits
from gateway.engine import TickEngine
from gateway.loop.scheduler import LoopMode
from gateway.rig.sim.params import RigParams
from gateway.rig.sim.rig import SimRig
from gateway.rig.sim.subject import SubjectConfig, VirtualSubject, gravity_from_params
from gateway.session.backend_client import BackendClient
from gateway.session.control import SessionControl, parse_start_difficulty
from gateway.session.recording import contract_problem
from gateway.session.runner import FinishedTask, ProtocolRunner
from gateway.session.sim_hooks import VirtualSubjectHooks
from tests.gateway.stream.test_ws_server import (
    make_options,
    make_settings,
    open_reader,
    started,
    until,
)
from tests.gateway.test_app import FakeBackend, task_metadata
from training.adaptation import AdaptivePhase, Difficulty, DifficultyBounds, adapt
from training.adjustment import AdjustmentRecord
from training.progression import limits_from_envelope
from training.protocol import get_template
from training.schemas import ProtocolSpec

pytestmark = pytest.mark.slow

SESSION = "5b1f0c9e-8d7a-4c2b-9e1f-0a1b2c3d4e61"
LIMITS = SafetyLimits.from_rom_deg(-30, 120)


@pytest.fixture
def engine() -> Iterator[TickEngine]:
    params = RigParams(seed=5)
    subject = VirtualSubject(SubjectConfig(seed=5), gravity_torque=gravity_from_params(params))
    eng = TickEngine(SimRig(params, subject), mode=LoopMode.FAST, limits=LIMITS)
    eng.subject = subject  # type: ignore[attr-defined]
    eng.open()
    eng.start(realtime=False)
    yield eng
    eng.close()


def adaptive_demo(**phase: Any) -> ProtocolSpec:
    spec = get_template("adaptive-demo")
    update = {"rest_s": 1.0, **phase}
    return spec.model_copy(update={"phases": [spec.phases[0].model_copy(update=update)]})


async def run(
    engine: TickEngine, spec: ProtocolSpec, **kw: Any
) -> tuple[ProtocolRunner, list[FinishedTask], list[EventMessage | DifficultyMessage]]:
    tasks: list[FinishedTask] = []
    messages: list[EventMessage | DifficultyMessage] = []

    async def keep(task: FinishedTask) -> None:
        tasks.append(task)

    runner = ProtocolRunner(
        engine,
        on_event=messages.append,
        on_task=keep,
        hooks=VirtualSubjectHooks(engine.subject),  # type: ignore[attr-defined]
        countdown_s=0.5,
        on_difficulty=messages.append,
    )
    outcome = await asyncio.wait_for(
        runner.run(spec, SESSION, limits=limits_from_envelope(LIMITS.envelope), **kw), 180
    )
    assert outcome == "finished"
    return runner, tasks, messages


def difficulty(task: FinishedTask) -> Difficulty:
    return Difficulty.model_validate(task.metadata["difficulty"])


def adjustment(task: FinishedTask) -> AdjustmentRecord | None:
    raw = task.metadata["adjustment"]
    return None if raw is None else AdjustmentRecord.model_validate(raw)


async def test_adaptive_phase_sets_each_task_within_bounds_and_uploads_every_step(
    engine: TickEngine,
) -> None:
    start = Difficulty(band_width_deg=5.0, speed_dps=9.0, peak_scale=0.9)
    spec = adaptive_demo()
    runner, tasks, messages = await run(engine, spec, start_difficulty={"adaptive": start})
    bounds = spec.phases[0].adaptive.bounds  # type: ignore[union-attr]
    practice, *scored = tasks
    assert practice.metadata["kind"] == "practice" and adjustment(practice) is None
    assert difficulty(practice) == start  # practice runs at the start difficulty, never adapts
    assert [t.metadata["task_index"] for t in scored] == [0, 1, 2, 3]  # no retries by default
    for task in tasks:
        # The contract the backend validates on ingest holds the new fields.
        assert contract_problem(task.metadata) is None
        d = difficulty(task)
        assert d.within(bounds)
        # What ran is what the difficulty says (peaks scaled from the template's).
        params = task.metadata["parameters"]
        assert params["band_width_deg"] == pytest.approx(d.band_width_deg)
        assert params["speed_dps"] == pytest.approx(d.speed_dps)
    assert difficulty(scored[0]) == start
    for prev, nxt in ((scored[0], scored[1]), (scored[1], scored[2])):
        rec = adjustment(prev)
        assert rec is not None and rec.before == difficulty(prev)
        assert difficulty(nxt) == rec.after  # the step from this task set the next one
        # Re-computed offline from the recorded inputs: the same step.
        again = adapt(rec.inputs, rec.before, rec.config, rec.bounds)
        assert again.after == rec.after and again.delta_k == rec.delta_k
    assert difficulty(scored[1]) != start  # it did adapt
    # SPEC §5: the last task shares the first's reference — and its difficulty.
    assert scored[3].metadata["parameters"] == scored[0].metadata["parameters"]
    assert adjustment(scored[3]) is None and adjustment(scored[2]) is not None
    assert runner.reached_difficulty == {"adaptive": adjustment(scored[2]).after}  # type: ignore[union-attr]
    # One difficulty message after each adjusting task's score, naming the next task.
    diffs = [m for m in messages if isinstance(m, DifficultyMessage)]
    assert [m.task_index for m in diffs] == [1, 2, 3]
    assert diffs[0].difficulty == difficulty(scored[1]) and diffs[0].previous == start
    assert diffs[2].difficulty == start and "repeats the first task" in diffs[2].reason
    for m in diffs:
        assert m.patient_message.startswith("The next task will be")
        i = messages.index(m)
        assert isinstance(messages[i - 1], EventMessage) and messages[i - 1].event == "score"


async def test_a_retry_keeps_the_failed_attempts_difficulty(engine: TickEngine) -> None:
    # Nobody scores 100: every task is retried once (two attempts at most).
    spec = adaptive_demo(retry_below_score=100.0, max_attempts_per_task=2)
    spec = spec.model_copy(
        update={"phases": [spec.phases[0].model_copy(update={"tasks": spec.phases[0].tasks[:3]})]}
    )
    _, tasks, _ = await run(engine, spec)
    scored = [t for t in tasks if t.metadata["kind"] == "task"]
    assert [(t.metadata["task_index"], t.metadata["attempt"]) for t in scored] == [
        (0, 1),
        (0, 2),
        (1, 1),
        (1, 2),
        (2, 1),
        (2, 2),
    ]
    first, retry = scored[0], scored[1]
    assert adjustment(first) is None  # below the retry score: no step before the retry
    assert difficulty(retry) == difficulty(first)
    rec = adjustment(retry)
    assert rec is not None and rec.before == difficulty(first)
    assert difficulty(scored[2]) == difficulty(scored[3]) == rec.after
    assert adjustment(scored[2]) is None and adjustment(scored[3]) is not None
    assert difficulty(scored[4]) == difficulty(first)  # the last repeats the first


def test_bounds_outside_the_position_limits_are_refused_naming_the_field() -> None:
    spec = adaptive_demo(adaptive=AdaptivePhase(bounds=DifficultyBounds(peak_scale_max=2.0)))
    narrow = SafetyLimits.from_rom_deg(-30, 60)
    with pytest.raises(ProtocolError) as err:
        SessionControl.check_fits(spec, narrow, "spec", "start_protocol")
    assert "phases.0.adaptive.bounds.peak_scale_max" in str(err.value)
    assert err.value.field == "spec"
    SessionControl.check_fits(adaptive_demo(), narrow, "spec", "start_protocol")  # defaults fit


def test_start_difficulty_is_read_and_checked() -> None:
    spec = adaptive_demo()
    assert parse_start_difficulty(None, spec) == {}
    assert parse_start_difficulty({}, spec) == {}
    got = parse_start_difficulty(
        {
            "adaptive": {"band_width_deg": 3.0, "speed_dps": 10.0, "peak_scale": 1.1},
            "no-such-phase": {"band_width_deg": 3.0, "speed_dps": 10.0, "peak_scale": 1.1},
        },
        spec,
    )
    assert got == {"adaptive": Difficulty(band_width_deg=3.0, speed_dps=10.0, peak_scale=1.1)}
    with pytest.raises(ValueError, match=r"start_difficulty\.adaptive\.speed_dps"):
        parse_start_difficulty(
            {"adaptive": {"band_width_deg": 3.0, "speed_dps": -1.0, "peak_scale": 1.0}}, spec
        )


def assignment(spec: ProtocolSpec, start: dict[str, Any] | None) -> dict[str, Any]:
    return {
        "session_id": SESSION,
        "protocol": spec.model_dump(mode="json"),
        "position_limits": {
            "theta_1_min_deg": -20.0,
            "theta_1_max_deg": 60.0,
            "theta_2_min_deg": -20.0,
            "theta_2_max_deg": 60.0,
        },
        **({"start_difficulty": start} if start is not None else {}),
    }


async def gateway_with(tmp_path: Path, fake: FakeBackend) -> GatewayApp:
    # Paced in real time (short tasks): a FAST loop floods a reader on a busy machine.
    client = BackendClient(
        "http://backend.test", "rig_token", transport=httpx.MockTransport(fake.handler)
    )
    settings = make_settings(tmp_path, backend_url="http://backend.test", rig_token="rig_token")
    return await started(
        GatewayApp(settings, make_options(heartbeat_interval_s=0.1), backend=client)
    )


def short_adaptive_demo(**phase: Any) -> ProtocolSpec:
    """adaptive-demo with 9 s tasks and small peaks: two tasks take seconds, paced."""
    spec = adaptive_demo(practice_runs=0, **phase)
    tasks = [
        t.model_copy(
            update={
                "duration_s": 9.0,
                "speed_dps": 16.0,
                "peaks_deg": [8.0, 12.0] if i in (0, 3) else [11.0, 9.0],
            }
        )
        for i, t in enumerate(spec.phases[0].tasks)
    ]
    return spec.model_copy(update={"phases": [spec.phases[0].model_copy(update={"tasks": tasks})]})


async def test_assigned_adaptive_session_starts_at_its_start_difficulty_and_tells_the_browser(
    tmp_path: Path,
) -> None:
    start = {"band_width_deg": 6.0, "speed_dps": 14.0, "peak_scale": 0.8}
    spec = short_adaptive_demo()
    fake = FakeBackend(assignment(spec, {"adaptive": start}))
    gw = await gateway_with(tmp_path, fake)
    try:
        await until(lambda: gw.sync is not None and gw.sync.assignment is not None)
        r = await open_reader(gw)
        await r.send({"type": "start_protocol", "session_id": SESSION})
        state = await r.wait_for(
            lambda m: m["type"] == "state" and m["protocol"]["difficulty"] is not None
        )
        assert state["protocol"]["difficulty"] == start
        msg = await r.wait_for(lambda m: m["type"] == "difficulty")
        assert msg["phase_index"] == 0 and msg["task_index"] == 1
        assert msg["previous"] == start and msg["direction"] in ("harder", "easier", "unchanged")
        assert msg["reason"] and msg["patient_message"].startswith("The next task will be")
        state = await r.wait_for(
            lambda m: m["type"] == "state" and m["protocol"]["difficulty_reason"] is not None
        )
        assert state["protocol"]["difficulty"] == msg["difficulty"]
        await until(lambda: len(fake.bodies) >= 1)
        meta = task_metadata(fake.bodies[0])
        assert meta["difficulty"] == start
        rec = AdjustmentRecord.model_validate(meta["adjustment"])
        assert rec.after == Difficulty.model_validate(msg["difficulty"])
        await r.send({"type": "stop"})
        await until(lambda: not gw.runner.running)
        await r.close()
    finally:
        await gw.stop()


async def test_assigned_session_with_bounds_beyond_its_limits_is_refused_before_motion(
    tmp_path: Path,
) -> None:
    spec = adaptive_demo(adaptive=AdaptivePhase(bounds=DifficultyBounds(band_width_max_deg=40.0)))
    fake = FakeBackend(assignment(spec, None))
    gw = await gateway_with(tmp_path, fake)
    try:
        await until(lambda: gw.sync is not None and gw.sync.assignment is not None)
        r = await open_reader(gw)
        mark = await r.send({"type": "start_protocol", "session_id": SESSION})
        err = await r.wait_for(lambda m: m["type"] == "error", after=mark)
        assert err["field"] == "session_id"
        assert "phases.0.adaptive.bounds" in err["message"]
        assert not gw.runner.running and not gw.engine.task_running
        assert fake.statuses == []  # never reported running: nothing moved
        # A malformed start difficulty is refused the same way, naming its field.
        bad_start = {"adaptive": {"band_width_deg": 0}}
        fake.assignment = assignment(adaptive_demo(), bad_start)
        await until(
            lambda: (
                gw.sync is not None
                and gw.sync.assignment is not None
                and gw.sync.assignment.start_difficulty == bad_start
            )
        )
        mark = await r.send({"type": "start_protocol", "session_id": SESSION})
        err = await r.wait_for(lambda m: m["type"] == "error", after=mark)
        assert "start_difficulty.adaptive" in err["message"], err
        await r.close()
    finally:
        await gw.stop()


def test_position_limits_become_subject_limits() -> None:
    limits = limits_from_envelope(SafetyLimits.from_rom_deg(-30, 120).envelope)
    lo, hi = limits.rom.common_rad
    assert math.degrees(lo) == pytest.approx(-30) and math.degrees(hi) == pytest.approx(120)
