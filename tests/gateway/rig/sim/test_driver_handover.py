"""Handing the simulated limb between the browser ("I'll drive") and the virtual subject.

Issue 12 item 2: handing the limb back to the virtual subject tripped the
500 °/s² acceleration limit within seconds, because the subject resumed its
own commanded trajectory (where it was when the browser took over) instead of
starting from where the handles are and how fast they move. Simulated time
throughout (``LoopMode.FAST``: engine time is tick·dt, nothing sleeps).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gateway.compose import build_engine, build_sim
from gateway.control.safety import SafetyLimits
from gateway.engine import (
    DriveMode,
    LoadReference,
    PreparedReference,
    SetDriveMode,
    StartTask,
    TickEngine,
)
from gateway.loop.scheduler import LoopMode
from gateway.rig.sim.subject import VirtualSubject
from gateway.rig.sim.switch import DriverSwitch
from training.reference import generate_reference
from training.schemas import TaskParameters

TICKS_PER_S = 1000


def build(seed: int) -> tuple[TickEngine, DriverSwitch, VirtualSubject]:
    """The app's simulated limb wiring (`gateway.compose.build_sim`), on a FAST engine."""
    parts = build_sim(seed)
    switch = parts.switch
    assert switch is not None
    engine = build_engine(parts.rig, mode=LoopMode.FAST, limits=SafetyLimits(), freeze_gc=False)
    engine.open()
    return engine, switch, switch.subject


def run_s(engine: TickEngine, seconds: float) -> None:
    engine.run(max_ticks=round(seconds * TICKS_PER_S))


def peak_accel_dps2(engine: TickEngine, since: int) -> float:
    cols = engine.ring.read_since(since).columns
    return float(
        np.degrees(np.max(np.abs(np.concatenate([cols["accel_1_rad_s2"], cols["accel_2_rad_s2"]]))))
    )


def drive_with_browser(
    engine: TickEngine, switch: DriverSwitch, targets_deg: list[float], each_s: float
) -> None:
    for target in targets_deg:
        switch.set_input(position_rad=math.radians(target))
        run_s(engine, each_s)


@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("targets_deg", [[5.0, 45.0], [60.0, 20.0, 70.0]])
def test_hand_back_mid_task_is_bumpless(seed: int, targets_deg: list[float]) -> None:
    engine, switch, subject = build(seed)
    ref = generate_reference(TaskParameters(duration_s=40.0, peaks_deg=[40.0]))
    engine.submit(LoadReference(PreparedReference.from_reference(ref)))
    engine.submit(SetDriveMode(DriveMode.ASSISTED))
    subject.set_task(ref, "active-assisted", "left-to-right", "bimanual")
    engine.submit(StartTask())
    run_s(engine, 3.0)
    assert engine.fault is None, engine.fault

    drive_with_browser(engine, switch, targets_deg, 2.5)  # "I'll drive", somewhere else
    assert switch.browser and engine.fault is None, engine.fault

    # Hand back while the browser still drives the handles towards its last target.
    switch.set_input(position_rad=math.radians(targets_deg[0]))
    run_s(engine, 0.3)
    mark = engine.ring.count
    assert switch.use_browser(False)
    run_s(engine, 12.0)
    assert engine.fault is None, engine.fault
    assert peak_accel_dps2(engine, mark) < 500.0
    # ...and the subject is back on its task: within the band's reach of the reference.
    row = engine.ring.latest()
    assert row is not None
    assert abs(math.degrees(row.theta_1_rad - row.theta_ref_rad)) < 5.0


@pytest.mark.parametrize("seed", [1, 2])
def test_hand_back_between_tasks_is_bumpless(seed: int) -> None:
    """Between tasks the subject holds a posture: it must not snap back to the old one."""
    engine, switch, subject = build(seed)
    engine.submit(SetDriveMode(DriveMode.COUPLED))
    subject.hold_posture(0.0)
    run_s(engine, 2.0)
    drive_with_browser(engine, switch, [50.0, 30.0], 2.5)
    switch.set_input(velocity_rad_s=math.radians(40.0))  # keys held: still moving
    run_s(engine, 0.3)
    mark = engine.ring.count
    switch.use_browser(False)
    run_s(engine, 6.0)
    assert engine.fault is None, engine.fault
    assert peak_accel_dps2(engine, mark) < 500.0
    # A hold_posture asked for later still moves there (bounded speed, no jump).
    subject.hold_posture(math.radians(10.0))
    run_s(engine, 6.0)
    assert engine.fault is None, engine.fault
    row = engine.ring.latest()
    assert row is not None
    assert math.degrees(row.theta_1_rad) == pytest.approx(10.0, abs=2.0)


def test_take_over_and_back_repeatedly() -> None:
    engine, switch, subject = build(4)
    ref = generate_reference(TaskParameters(duration_s=60.0, peaks_deg=[30.0, 50.0]))
    engine.submit(LoadReference(PreparedReference.from_reference(ref)))
    engine.submit(SetDriveMode(DriveMode.ASSISTED))
    subject.set_task(ref, "active-assisted", "left-to-right", "bimanual")
    engine.submit(StartTask())
    run_s(engine, 2.0)
    for k in range(5):
        drive_with_browser(engine, switch, [10.0 + 12.0 * k], 1.5)
        switch.use_browser(False)
        run_s(engine, 3.0)
        assert engine.fault is None, (k, engine.fault)
