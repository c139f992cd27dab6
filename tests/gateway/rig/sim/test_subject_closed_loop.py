"""Virtual and interactive subjects in the closed loop with SimRig + controller + safety."""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

from gateway.control.controller import MasterSlaveController
from gateway.control.estimator import CountsEstimator
from gateway.control.safety import Estimates, SafetySupervisor
from gateway.experiments.virtual_session import quick_task, run_virtual_phase
from gateway.rig.base import Command
from gateway.rig.sim.interactive import InteractiveConfig, InteractiveLimb
from gateway.rig.sim.params import RigParams
from gateway.rig.sim.rig import LimbTorqueSource, SimRig
from gateway.rig.sim.subject import SubjectConfig, VirtualSubject, gravity_from_params


@dataclass
class State:
    theta_1_rad: float = 0.0
    omega_1_rad_s: float = 0.0
    theta_2_rad: float = 0.0
    omega_2_rad_s: float = 0.0


def test_sources_satisfy_the_protocol() -> None:
    assert isinstance(VirtualSubject(), LimbTorqueSource)
    assert isinstance(InteractiveLimb(), LimbTorqueSource)


# --- virtual subject, closed loop ----------------------------------------------------------
def test_short_task_scores_plausibly() -> None:
    result = run_virtual_phase(1, 10.0, seed=1)
    (task,) = result["tasks"]
    assert task["fault"] is None and task["completed"]
    assert 50.0 <= task["score"] <= 95.0
    assert task["theta_sd_deg"] < 2.0
    assert task["max_gap_deg"] < 1.0  # the controller keeps the handles mirrored
    assert result["first_to_last"] == {}  # one task: no effect to report


@pytest.mark.parametrize(
    ("mode", "direction", "pattern"),
    [
        ("active-resisted", "right-to-left", "bimanual"),
        ("passive-driven", "left-to-right", "bimanual"),
        ("active-assisted", "right-to-left", "unilateral"),
    ],
)
def test_every_role_tracks_without_faults(mode: str, direction: str, pattern: str) -> None:
    result = run_virtual_phase(
        1, 8.0, mode=mode, direction=direction, pattern=pattern, seed=1, settle_s=0.5
    )
    (task,) = result["tasks"]
    assert task["fault"] is None
    assert task["score"] > 45.0
    assert result["config"]["measured_side"] == (2 if direction == "left-to-right" else 1)


def test_practice_improves_tracking() -> None:
    # Same seed → the same noise realisations; only the learned parameters differ.
    naive = run_virtual_phase(
        1, 10.0, seed=4, settle_s=0.5, subject=SubjectConfig(seed=4, tasks_done_initial=0)
    )
    practised = run_virtual_phase(
        1, 10.0, seed=4, settle_s=0.5, subject=SubjectConfig(seed=4, tasks_done_initial=30)
    )
    a, b = naive["tasks"][0], practised["tasks"][0]
    assert b["theta_rms_deg"] < a["theta_rms_deg"]
    assert b["score"] > a["score"]


def test_phase_reports_first_to_last() -> None:
    result = run_virtual_phase(2, 8.0, seed=2, settle_s=0.2)
    assert [t["task"] for t in result["tasks"]] == [1, 2]
    assert result["tasks"][1]["learned"]["tasks_done"] == 1
    ftl = result["first_to_last"]["theta_sd_deg"]
    assert ftl["change"] == pytest.approx(ftl["last"] - ftl["first"])
    # task 1 and the last task share one reference (SPEC §5)
    assert result["tasks"][0]["peaks_deg"] == result["tasks"][-1]["peaks_deg"]


def test_quick_task_fits_short_durations() -> None:
    assert quick_task().peaks_deg == [60.0, 75.0, 50.0]
    assert quick_task(30.0).duration_s == 30.0
    assert len(quick_task(10.0).peaks_deg) == 1


# --- interactive limb ----------------------------------------------------------------
def run_loop(source: LimbTorqueSource, seconds: float, params: RigParams | None = None) -> SimRig:
    params = params or RigParams()
    rig = SimRig(params, source)
    rig.configure()
    rig.activate()
    ctl = MasterSlaveController()
    e1, e2 = CountsEstimator(params.gear_ratio_1), CountsEstimator(params.gear_ratio_2)
    safety = SafetySupervisor()
    est = Estimates()
    for _ in range(round(seconds / rig.dt_s)):
        s = rig.read()
        est.theta_1, est.omega_1, est.accel_1 = e1.update(s.counts_1)
        est.theta_2, est.omega_2, est.accel_2 = e2.update(s.counts_2)
        duty = ctl.update(est.theta_1, est.omega_1, est.theta_2, est.omega_2)
        rig.write(safety.check(s.t_s, est, s, Command(duty, True, True)))
    assert safety.fault is None, safety.fault
    return rig


def test_interactive_position_target_moves_both_handles() -> None:
    params = RigParams()
    limb = InteractiveLimb(gravity_torque=gravity_from_params(params), mode="active-assisted")
    limb.set_input(position_rad=math.radians(20.0))
    rig = run_loop(limb, 2.5, params)
    ph = rig.physics
    assert math.degrees(ph.theta_1) == pytest.approx(20.0, abs=3.0)
    assert math.degrees(ph.theta_2) == pytest.approx(math.degrees(ph.theta_1), abs=1.0)


def test_interactive_target_is_rate_limited_and_bounded() -> None:
    cfg = InteractiveConfig(max_angle_rad=math.radians(30.0))
    limb = InteractiveLimb(cfg)
    limb.set_input(position_rad=10.0)  # far beyond the bound
    prev = None
    for i in range(3000):
        limb.torques(i * 1e-3, State())
        target = limb.target_rad
        assert target is not None
        if prev is not None:
            assert target - prev <= cfg.max_target_speed_rad_s * 1e-3 + 1e-12
        prev = target
    assert limb.target_rad == pytest.approx(math.radians(30.0))


def test_interactive_velocity_input_times_out() -> None:
    limb = InteractiveLimb()
    limb.set_input(velocity_rad_s=0.5)
    for i in range(200):
        limb.torques(i * 1e-3, State())
    moving = limb.target_rad
    for i in range(200, 1500):  # no refresh for > velocity_timeout_s
        limb.torques(i * 1e-3, State())
    stopped = limb.target_rad
    limb.torques(1.5, State())
    assert moving is not None and stopped is not None and moving > 0.0
    assert limb.target_rad == pytest.approx(stopped)


def test_interactive_other_limb_follows_mode() -> None:
    for mode, sign in (("active-assisted", 1.0), ("active-resisted", -1.0)):
        limb = InteractiveLimb(mode=mode, direction="right-to-left")
        limb.set_input(velocity_rad_s=0.3)
        for i in range(250):  # within the velocity input's timeout
            tau = limb.torques(i * 1e-3, State())
        assert tau[1] > 0.0  # right limb is active and pushes up
        assert tau[0] * sign > 0.0  # left helps (assisted) or resists (resisted)
    limb = InteractiveLimb(direction="left-to-right", pattern="unilateral")
    limb.set_input(velocity_rad_s=0.3)
    assert all(limb.torques(i * 1e-3, State())[1] == 0.0 for i in range(300))
    limb.set_mode("active-assisted", "right-to-left", "unilateral")
    assert all(limb.torques(0.3 + i * 1e-3, State())[0] == 0.0 for i in range(300))
    with pytest.raises(ValueError):
        limb.set_mode("hovering", "right-to-left", "unilateral")
    limb.set_positioning(True)  # between tasks both handles are held together
    assert all(limb.torques(0.6 + i * 1e-3, State())[0] != 0.0 for i in range(1, 50))


def test_interactive_input_validation_and_threads() -> None:
    limb = InteractiveLimb()
    with pytest.raises(ValueError):
        limb.set_input(position_rad=0.1, velocity_rad_s=0.1)
    with pytest.raises(ValueError):
        limb.set_input(position_rad=math.nan)
    stop = threading.Event()

    def writer() -> None:
        k = 0
        while not stop.is_set():
            limb.set_input(velocity_rad_s=0.2 if k % 2 else -0.2)
            k += 1

    t = threading.Thread(target=writer)
    t.start()
    try:
        for i in range(5000):
            tau = limb.torques(i * 1e-3, State())
            assert all(math.isfinite(x) for x in tau)
    finally:
        stop.set()
        t.join()


def test_interactive_limb_through_the_tick_engine() -> None:
    from gateway.engine import DriveMode, LimbInput, TickEngine
    from gateway.loop.scheduler import LoopMode

    params = RigParams()
    limb = InteractiveLimb(gravity_torque=gravity_from_params(params))
    engine = TickEngine(
        SimRig(params, limb),
        mode=LoopMode.FAST,
        drive_mode=DriveMode.ASSISTED,
        limb_input_sink=limb.set_input,
    )
    engine.open()
    engine.submit(LimbInput(position_rad=math.radians(15.0)))
    engine.run(max_ticks=2500)
    assert engine.fault is None
    row = engine.ring.latest()
    assert row is not None
    assert math.degrees(row.theta_2_rad) == pytest.approx(15.0, abs=3.0)
    engine.close()


@dataclass(frozen=True)
class Hold:
    """A reference that does not move (what the runner uses to align the handles)."""

    t_s: Any
    theta_ref_rad: Any


@pytest.mark.parametrize("how", ["hold_posture", "reference"])
@pytest.mark.parametrize(
    ("mode", "pattern"),
    [
        ("active-assisted", "bimanual"),
        ("passive-driven", "bimanual"),
        ("active-resisted", "unilateral"),
    ],
)
def test_subject_aligns_free_handles_at_the_start_angle(mode: str, pattern: str, how: str) -> None:
    from gateway.rig.base import SAFE_COMMAND
    from gateway.rig.sim.physics import PhysicsState

    params = RigParams()
    vs = VirtualSubject(SubjectConfig(seed=5), gravity_torque=gravity_from_params(params))
    rig = SimRig(params, vs)
    rig.configure()
    rig.activate()
    rig.physics.set_state(PhysicsState(0.0, math.radians(12.0), 0.0, math.radians(-3.0), 0.0))
    start = math.radians(25.0)
    n = 6000
    # The roles of the coming task are known; the hold must not depend on them.
    vs.set_task(Hold(np.arange(n) * 1e-3, np.full(n, start)), mode, "right-to-left", pattern)
    if how == "hold_posture":
        vs.hold_posture(start)
    peak = 0.0
    for _ in range(n):  # relay open: the handles are independent
        rig.read()
        rig.write(SAFE_COMMAND)
        info = rig.physics.info
        peak = max(peak, abs(info.accel_1_rad_s2), abs(info.accel_2_rad_s2))
    ph = rig.physics
    assert abs(math.degrees(ph.theta_1 - ph.theta_2)) < 1.0
    assert math.degrees(ph.theta_1) == pytest.approx(25.0, abs=1.5)
    assert abs(math.degrees(ph.omega_1)) < 2.0 and abs(math.degrees(ph.omega_2)) < 2.0
    assert math.degrees(peak) < 400.0  # well inside the 500 °/s² trip
    vs.end_task()
    assert vs.tasks_done == 0  # positioning is not practice
