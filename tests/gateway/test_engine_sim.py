"""Closed loop on the simulator: determinism and tracking with the virtual subject."""

from __future__ import annotations

import math

import numpy as np

from gateway.engine import DriveMode, LoadReference, PreparedReference, StartTask, TickEngine
from gateway.rig.sim.params import RigParams
from gateway.rig.sim.rig import SimRig
from gateway.rig.sim.subject import VirtualSubject, gravity_from_params
from training.reference import generate_reference
from training.schemas import TaskParameters


def run_session(seed: int, ticks: int = 3000) -> dict[str, np.ndarray]:
    params = RigParams(seed=seed)
    subject = VirtualSubject(gravity_torque=gravity_from_params(params))
    rig = SimRig(params, limb_source=subject)
    ref = generate_reference(TaskParameters(duration_s=20.0, peaks_deg=[30.0]))
    subject.set_task(ref, "active-assisted", "left-to-right", "bimanual", t_start_s=0.0)
    eng = TickEngine(rig, drive_mode=DriveMode.ASSISTED)
    eng.open()
    eng.submit(LoadReference(PreparedReference.from_reference(ref)))
    eng.submit(StartTask())
    eng.run(max_ticks=ticks)
    assert eng.fault is None, eng.fault
    return eng.ring.read_since(0).columns


def test_same_seed_same_run() -> None:
    a, b = run_session(7), run_session(7)
    for name in a:
        if name == "host_t_s":  # when the host read each tick (for LSL stamps): the wall clock
            continue
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


def test_assisted_loop_tracks_the_master() -> None:
    cols = run_session(1, ticks=6000)
    gap = np.abs(cols["theta_1_rad"] - cols["theta_2_rad"])
    assert math.degrees(gap.max()) < 1.0
    assert math.degrees(cols["theta_1_rad"].max()) > 10.0  # the subject did move
    assert np.all(np.abs(cols["duty"]) <= 1.0)
