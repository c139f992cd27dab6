"""SimRig: lifecycle, quantised sensing, relay/bridge commands, seeded determinism."""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
import pytest

from gateway.rig.base import (
    COUNTS_PER_MOTOR_REV,
    SAFE_COMMAND,
    Command,
    LifecycleError,
    RigState,
    StatusBits,
)
from gateway.rig.sim import LimbTorqueSource, PhysicsState, RigParams, SimRig


class ConstantLimbs:
    def __init__(self, tau_1: float, tau_2: float) -> None:
        self.tau = (tau_1, tau_2)
        self.calls = 0

    def torques(self, t_s: float, state: PhysicsState) -> tuple[float, float]:
        self.calls += 1
        return self.tau


def _active(params: RigParams | None = None, limbs: LimbTorqueSource | None = None) -> SimRig:
    rig = SimRig(params, limbs)
    rig.configure()
    rig.activate()
    return rig


def test_lifecycle_and_time() -> None:
    rig = SimRig()
    with pytest.raises(LifecycleError):
        rig.read()
    rig.configure()
    assert rig.state is RigState.INACTIVE
    # inactive: sensing only, whatever is asked the safe state is applied
    applied = rig.write(Command(duty=0.5, bridge_enabled=True, relay_closed=True))
    assert applied == SAFE_COMMAND
    assert rig.t_s == pytest.approx(1e-3)
    rig.activate()
    cmd = Command(duty=1.7, bridge_enabled=True, relay_closed=True)
    assert rig.write(cmd).duty == 1.0  # clamped to the PWM range
    s = rig.read()
    assert s.status & StatusBits.RELAY_CLOSED and s.status & StatusBits.BRIDGE_ENABLED
    t = rig.t_s
    rig.deactivate()  # applies the safe state without advancing time
    assert rig.t_s == t
    assert rig.applied == SAFE_COMMAND
    rig.finalize()
    final: RigState = rig.state  # (a fresh read: mypy narrowed rig.state above)
    assert final is RigState.FINALIZED


def test_gear_ratios_follow_params() -> None:
    rig = SimRig(RigParams(gear_ratio_1=66, gear_ratio_2=43))
    assert rig.gear_ratios == (66.0, 43.0)


def test_disabled_bridge_applies_no_duty() -> None:
    rig = _active()
    applied = rig.write(Command(duty=0.8, bridge_enabled=False, relay_closed=True))
    assert applied.duty == 0.0 and applied.relay_closed


def test_encoder_quantisation() -> None:
    rig = _active(RigParams().without_limbs())
    theta = 0.3
    rig.physics.set_state(PhysicsState(theta_1_rad=theta, theta_2_rad=-theta))
    s = rig.read()
    per_rad = COUNTS_PER_MOTOR_REV * 66 / (2 * math.pi)
    assert s.counts_1 == math.floor(theta * per_rad)
    assert s.counts_2 == math.floor(-theta * per_rad)
    assert abs(s.counts_1 / per_rad - theta) < 1 / per_rad
    assert s.torque_1_nm is None  # no transducers by default


def test_limb_source_is_called_once_per_tick_and_drives_the_handle() -> None:
    limbs = ConstantLimbs(1.0, 0.0)
    rig = _active(RigParams().without_limbs(), limbs)
    for _ in range(300):
        rig.read()
        rig.write(SAFE_COMMAND)
    assert limbs.calls == 300
    assert rig.physics.omega_1 > 0.5 and rig.physics.omega_2 == 0.0
    rig.set_limb_source(None)
    rig.write(SAFE_COMMAND)
    assert limbs.calls == 300


def test_current_limit_status_bit() -> None:
    rig = _active(RigParams().without_limbs(limb_inertia_kg_m2_2=1e6))
    rig.write(Command(duty=1.0, bridge_enabled=True, relay_closed=True))
    s = rig.read()
    assert s.status & StatusBits.CURRENT_LIMITED
    assert s.loop_current_a == pytest.approx(3.0)


def _record(seed: int) -> np.ndarray:
    params = RigParams(torque_channels=True, torque_noise_nm=0.01, current_noise_a=0.01, seed=seed)
    rig = _active(params, ConstantLimbs(2.5, -0.3))
    rows = []
    for k in range(400):
        s = rig.read()
        assert s.torque_1_nm is not None and s.torque_2_nm is not None
        rows.append((s.counts_1, s.counts_2, s.loop_current_a, s.torque_1_nm, s.torque_2_nm))
        duty = 0.2 * math.sin(k * 0.05)
        rig.write(Command(duty=duty, bridge_enabled=True, relay_closed=True))
    return np.array(rows)


def test_seeded_noise_is_deterministic() -> None:
    a, b, c = _record(7), _record(7), _record(8)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    # the noise is on the measurement channels only, not on the physics
    assert np.array_equal(a[:, :2], c[:, :2])


def test_torque_transducer_reads_the_applied_torque_at_steady_state() -> None:
    params = RigParams(torque_channels=True, torque_noise_nm=0.0).without_limbs()
    rig = _active(params, ConstantLimbs(1.0, -0.2))
    for _ in range(2000):
        rig.write(Command(duty=0.0, bridge_enabled=True, relay_closed=True))
    s = rig.read()
    assert s.status & StatusBits.TORQUE_CHANNELS
    assert s.torque_1_nm == pytest.approx(1.0, abs=0.01)
    assert s.torque_2_nm == pytest.approx(-0.2, abs=0.01)


class SwappedLimbs:
    def __init__(self, inner: LimbTorqueSource) -> None:
        self.inner = inner

    def torques(self, t_s: float, state: PhysicsState) -> tuple[float, float]:
        mirrored = PhysicsState(
            -state.i_a, state.theta_2_rad, state.omega_2_rad_s, state.theta_1_rad,
            state.omega_1_rad_s,
        )  # fmt: skip
        tau_1, tau_2 = self.inner.torques(t_s, mirrored)
        return tau_2, tau_1


class PushPull:
    def torques(self, t_s: float, state: PhysicsState) -> tuple[float, float]:
        return 1.2 + 0.8 * math.sin(2 * math.pi * 0.9 * t_s) - 0.5 * state.omega_1_rad_s, -0.4


def test_closed_loop_mirror_symmetry() -> None:
    """Swapping the sides (rig, limbs, master) with the tracking controller mirrors the run."""
    from gateway.control.controller import ControllerOptions, MasterSlaveController
    from gateway.control.estimator import CountsEstimator

    params = RigParams(gear_ratio_1=66, gear_ratio_2=43, limb_mass_kg_2=1.0)
    runs = []
    # the master is pinned: the controller's at-rest default (side 1) is not mirror-symmetric
    cases: tuple[tuple[RigParams, LimbTorqueSource, Literal[1, 2]], ...] = (
        (params, PushPull(), 1),
        (params.mirrored(), SwappedLimbs(PushPull()), 2),
    )
    for p, limbs, master in cases:
        rig = _active(p, limbs)
        est = (CountsEstimator(p.gear_ratio_1), CountsEstimator(p.gear_ratio_2))
        ctrl = MasterSlaveController(options=ControllerOptions(fixed_master=master))
        rows = []
        for _ in range(1500):
            s = rig.read()
            th1, w1, _ = est[0].update(s.counts_1)
            th2, w2, _ = est[1].update(s.counts_2)
            alpha = ctrl.update(th1, w1, th2, w2)
            rig.write(Command(duty=alpha, bridge_enabled=True, relay_closed=True))
            rows.append((s.counts_1, s.counts_2, alpha, rig.physics.i))
        runs.append(np.array(rows))
    a, b = runs
    assert np.abs(a[:, 0]).max() > 1000  # it moved
    assert np.array_equal(a[:, 0], b[:, 1]) and np.array_equal(a[:, 1], b[:, 0])
    assert np.allclose(a[:, 2], -b[:, 2], rtol=0, atol=1e-9)
    assert np.allclose(a[:, 3], -b[:, 3], rtol=0, atol=1e-9)
