"""The protocol runner on a real TickEngine (fast, un-paced), simulator and virtual subject."""

from __future__ import annotations

import asyncio
from collections.abc import Iterator
from typing import Any

import pytest

from contracts.ws import EventMessage
from gateway.control.safety import SafetyLimits
from gateway.engine import EStop, Reset, TickEngine
from gateway.loop.scheduler import LoopMode
from gateway.rig.sim.params import RigParams
from gateway.rig.sim.rig import SimRig
from gateway.rig.sim.subject import SubjectConfig, VirtualSubject, gravity_from_params
from gateway.session.runner import FinishedTask, ProtocolRunner
from gateway.session.sim_hooks import VirtualSubjectHooks
from training.protocol import get_template
from training.schemas import ProtocolSpec

pytestmark = pytest.mark.slow


@pytest.fixture
def engine() -> Iterator[TickEngine]:
    params = RigParams(seed=3)
    subject = VirtualSubject(SubjectConfig(seed=3), gravity_torque=gravity_from_params(params))
    rig = SimRig(params, subject)
    eng = TickEngine(rig, mode=LoopMode.FAST, limits=SafetyLimits.from_rom_deg(-30, 120))
    eng.subject = subject  # type: ignore[attr-defined]
    eng.open()
    eng.start(realtime=False)
    yield eng
    eng.close()


def short_demo() -> ProtocolSpec:
    spec = get_template("quick-demo")
    return spec.model_copy(update={"phases": [spec.phases[0].model_copy(update={"rest_s": 1.0})]})


def make_runner(
    engine: TickEngine,
) -> tuple[ProtocolRunner, list[EventMessage], list[FinishedTask]]:
    events: list[EventMessage] = []
    tasks: list[FinishedTask] = []

    async def keep(task: FinishedTask) -> None:
        tasks.append(task)

    runner = ProtocolRunner(
        engine,
        on_event=events.append,
        on_task=keep,
        hooks=VirtualSubjectHooks(engine.subject),
        countdown_s=0.5,
    )  # type: ignore[attr-defined]
    return runner, events, tasks


async def test_quick_demo_records_every_attempt_with_scores(engine: TickEngine) -> None:
    runner, events, tasks = make_runner(engine)
    outcome = await asyncio.wait_for(runner.run(short_demo(), "s-1"), timeout=120)
    assert outcome == "finished"
    kinds = [t.metadata["kind"] for t in tasks]
    assert kinds[0] == "practice" and kinds.count("task") >= 2
    for task in tasks:
        meta = task.metadata
        assert meta["session_id"] == "s-1" and meta["status"] == "completed"
        n = len(task.channels["t_s"])
        assert n == 20_000  # every tick of the 20 s task, no more, no less
        assert task.channels["t_s"][1] - task.channels["t_s"][0] == pytest.approx(1e-3)
        assert task.score is not None and 0 <= task.score <= 100
    scores = [e for e in events if e.event == "score"]
    assert len(scores) == len(tasks)
    beeps = [e for e in events if e.event == "beep"]
    assert len(beeps) == 2 * len(tasks)  # start and end of every task
    assert events[0].event == "protocol_start" and events[-1].event == "protocol_end"
    assert runner.status.status == "finished"


async def test_fault_aborts_task_keeps_it_and_pauses_until_reset_and_resume(
    engine: TickEngine,
) -> None:
    runner, events, tasks = make_runner(engine)
    run = asyncio.create_task(runner.run(short_demo(), "s-2"))
    while not (tasks or engine.task_running):
        await asyncio.sleep(0.01)
    await asyncio.sleep(0.2)
    engine.submit(EStop("test"))
    while not (tasks and tasks[-1].metadata["status"] == "aborted"):
        await asyncio.sleep(0.01)
    assert runner.status.status == "faulted"
    assert (
        "e-stop" in tasks[-1].metadata["fault_reason"].lower()
        or "estop" in tasks[-1].metadata["fault_reason"].lower()
    )
    aborted_index = tasks[-1].metadata["task_index"]
    aborted_attempt = tasks[-1].metadata["attempt"]
    # Resume without a reset does nothing: the fault is still latched.
    runner.resume()
    await asyncio.sleep(0.3)
    assert runner.status.status == "faulted" and not engine.task_running
    engine.submit(Reset())
    while engine.fault is not None:
        await asyncio.sleep(0.01)
    runner.resume()
    outcome = await asyncio.wait_for(run, timeout=120)
    assert outcome == "finished"
    rerun = [
        t
        for t in tasks
        if t.metadata["task_index"] == aborted_index
        and t.metadata["attempt"] == aborted_attempt + 1
    ]
    assert rerun and rerun[0].metadata["status"] == "completed"
    assert any(e.event == "resumed" for e in events)


async def test_fault_reset_during_a_rest_waits_for_the_therapists_resume(
    engine: TickEngine,
) -> None:
    spec = get_template("quick-demo")
    spec = spec.model_copy(update={"phases": [spec.phases[0].model_copy(update={"rest_s": 30.0})]})
    runner, events, tasks = make_runner(engine)
    run = asyncio.create_task(runner.run(spec, "s-rest"))
    while not any(e.event == "rest_start" for e in events):
        await asyncio.sleep(0.01)
    done_before = len(tasks)
    engine.submit(EStop("test during rest"))
    while engine.fault is None:
        await asyncio.sleep(0.01)
    engine.submit(Reset())
    while engine.fault is not None:
        await asyncio.sleep(0.01)
    # Well past the end of the 30 s rest in engine time: still held, no task started.
    target = engine.ticks + round(40.0 / engine.dt_s)
    while engine.ticks < target:
        await asyncio.sleep(0.01)
    assert runner.status.status == "faulted"
    assert not engine.task_running and len(tasks) == done_before
    runner.resume()
    outcome = await asyncio.wait_for(run, timeout=120)
    assert outcome == "finished"
    assert any(e.event == "resumed" for e in events)


async def test_stop_ends_the_protocol_and_frees_the_handles(engine: TickEngine) -> None:
    runner, events, tasks = make_runner(engine)
    run = asyncio.create_task(runner.run(short_demo()))
    while not engine.task_running:
        await asyncio.sleep(0.01)
    await asyncio.sleep(0.05)
    runner.stop()
    assert await asyncio.wait_for(run, timeout=30) == "stopped"
    await asyncio.sleep(0.05)
    latest: Any = engine.ring.latest()
    assert latest is not None and latest.flags & 1 == 0  # relay open
    assert events[-1].event == "stopped"
    # The attempt cut short is kept and marked, never dropped.
    assert tasks and tasks[-1].metadata["status"] == "aborted"
    assert tasks[-1].metadata["fault_reason"] == "stopped by therapist"
    assert tasks[-1].metadata["emf_constant_v_s"] > 0
