"""MasterSlaveController: Eq. 14–15 and Table II of [LI] §3.2.2 (SPEC §2)."""

from __future__ import annotations

import itertools
import math

import pytest
from pydantic import ValidationError

from gateway.control.controller import ControllerGains, ControllerOptions, MasterSlaveController

# Table II of [LI]: (master side, ω1, ω2) without supplementary energy → sign of α.
TABLE_II = [
    pytest.param(1, 1.0, 0.8, +1, id="M1-master-clockwise"),
    pytest.param(1, -1.0, -0.8, -1, id="M1-master-counterclockwise"),
    pytest.param(2, 0.8, 1.0, -1, id="M2-master-clockwise"),
    pytest.param(2, -0.8, -1.0, +1, id="M2-master-counterclockwise"),
]


@pytest.mark.parametrize(("master", "w1", "w2", "sign"), TABLE_II)
def test_table_ii_direction_signal(master: int, w1: float, w2: float, sign: int) -> None:
    ctl = MasterSlaveController()
    theta_1 = theta_2 = 0.0
    for _ in range(20):
        theta_1 += w1 * 1e-3
        theta_2 += w2 * 1e-3
        alpha = ctl.update(theta_1, w1, theta_2, w2)
        assert math.copysign(1.0, alpha) == sign
    assert ctl.master == master


@pytest.mark.parametrize(("master", "w1", "w2", "sign"), TABLE_II)
def test_table_ii_with_fixed_master(master: int, w1: float, w2: float, sign: int) -> None:
    ctl = MasterSlaveController(options=ControllerOptions(fixed_master=master))  # type: ignore[arg-type]
    alpha = ctl.update(0.0, w1, 0.0, w2)
    assert ctl.master == master
    assert math.copysign(1.0, alpha) == sign


def _only_kd(side: int) -> MasterSlaveController:
    gains = ControllerGains(
        kp_omega=1.0, ki_omega=0.0, kd_omega=0.01, kp_theta=0.0, ki_theta=0.0, kd_theta=0.0
    )
    opts = ControllerOptions(derivative_cutoff_hz=0.0, fixed_master=side)  # type: ignore[arg-type]
    return MasterSlaveController(gains, options=opts)


def test_derivative_acts_on_follower_only_master_1() -> None:
    ctl = _only_kd(1)
    ctl.update(0.0, 0.0, 0.0, 0.0)
    # Master (1) accelerates: no derivative kick, α is just the P term.
    assert ctl.update(0.0, 0.5, 0.0, 0.0) == pytest.approx(0.5)
    # Follower (2) accelerates by 0.1 rad/s in 1 ms → dω_f/dt = 100 rad/s².
    assert ctl.update(0.0, 0.5, 0.0, 0.1) == pytest.approx(0.4 - 0.01 * 100.0)


def test_derivative_acts_on_negated_terminal_1_when_2_is_master() -> None:
    ctl = _only_kd(2)
    ctl.update(0.0, 0.0, 0.0, 0.0)
    assert ctl.update(0.0, 0.0, 0.0, 0.5) == pytest.approx(-0.5)
    # ω_f = −ω1: terminal 1 speeding up positively *adds* Kd·dω1/dt.
    assert ctl.update(0.0, 0.1, 0.0, 0.5) == pytest.approx(-0.4 + 0.01 * 100.0)


def test_duty_clamped_and_integrator_does_not_wind_up() -> None:
    ctl = MasterSlaveController()
    for _ in range(2000):  # 2 s of a 10° gap: saturates hard
        alpha = ctl.update(math.radians(10.0), 0.0, 0.0, 0.0)
        assert -1.0 <= alpha <= 1.0
    assert alpha > 0.99
    # Error reverses: without anti-windup the integral would hold α at +1
    # for a long time; with it, α leaves saturation within a few ticks.
    ticks = 0
    while ctl.update(0.0, 0.0, math.radians(2.0), 0.0) >= 1.0 and ticks < 50:
        ticks += 1
    assert ticks < 10


def test_master_reselected_at_each_onset_with_hysteresis() -> None:
    ctl = MasterSlaveController()
    assert ctl.master is None
    # Below onset speed nothing is selected (hysteresis band).
    for _ in range(10):
        ctl.update(0.0, 0.15, 0.0, 0.1)
    assert ctl.master is None and not ctl.moving
    ctl.update(0.0, 0.5, 0.0, 0.1)
    assert ctl.master == 1 and ctl.moving
    # Terminal 2 becoming faster mid-motion does not steal mastership.
    for _ in range(50):
        ctl.update(0.0, 0.3, 0.0, 1.0)
    assert ctl.master == 1
    # Slow, but still above the rest threshold: still moving.
    for _ in range(200):
        ctl.update(0.0, 0.1, 0.0, 0.1)
    assert ctl.moving
    # Both at rest for the dwell time, then terminal 2 starts first.
    for _ in range(90):  # shorter than the 100 ms dwell: still "moving"
        ctl.update(0.0, 0.0, 0.0, 0.0)
    assert ctl.moving
    for _ in range(20):
        ctl.update(0.0, 0.0, 0.0, 0.0)
    assert not ctl.moving
    ctl.update(0.0, 0.1, 0.0, 0.4)
    assert ctl.master == 2 and ctl.switches == 1


def test_bumpless_switch_when_master_changes() -> None:
    def run(tau: float) -> float:
        ctl = MasterSlaveController(options=ControllerOptions(bumpless_tau_s=tau, fixed_master=1))
        worst = 0.0
        prev = None
        th1 = th2 = 0.0
        for k in range(400):
            w1, w2 = 1.0, 0.95
            th1 += w1 * 1e-3
            th2 += w2 * 1e-3
            if k == 200:
                ctl.set_fixed_master(2)
            a = ctl.update(th1, w1, th2, w2)
            if prev is not None and k >= 195:
                worst = max(worst, abs(a - prev))
            prev = a
        assert ctl.master == 2
        return worst

    abrupt, smooth = run(0.0), run(0.02)
    assert smooth < abrupt / 5


def test_reset_clears_state() -> None:
    ctl = MasterSlaveController()
    for _ in range(100):
        ctl.update(0.1, 1.0, 0.0, 0.5)
    ctl.reset()
    assert ctl.master is None and ctl.integral_theta == 0.0 and ctl.integral_omega == 0.0
    assert ctl.update(0.0, 0.0, 0.0, 0.0) == 0.0


def test_deterministic() -> None:
    def run() -> list[float]:
        ctl = MasterSlaveController()
        return [ctl.update(0.01 * k, math.sin(k), 0.0, math.cos(k)) for k in range(300)]

    assert run() == run()


def test_bad_options_rejected_naming_the_field() -> None:
    with pytest.raises(ValidationError, match="rest_speed_rad_s"):
        ControllerOptions(rest_speed_rad_s=0.5, onset_speed_rad_s=0.2)
    with pytest.raises(ValidationError, match="duty_limit"):
        ControllerOptions(duty_limit=1.5)
    with pytest.raises(ValidationError, match="kp_theta"):
        ControllerGains(kp_theta=-1.0)


def test_bumpless_engagement_ramps_an_initial_gap_closed() -> None:
    gap = math.radians(3.0)
    ctl = MasterSlaveController()
    first = ctl.update(gap, 0.0, 0.0, 0.0)
    assert abs(first) < 1e-3  # no 2·gap (≈0.1 duty) kick when the loop closes
    alphas = [ctl.update(gap, 0.0, 0.0, 0.0) for _ in range(100)]
    assert all(b >= a for a, b in itertools.pairwise(alphas))  # duty grows gently
    abrupt = MasterSlaveController(options=ControllerOptions(engage_gap_rate_rad_s=0.0))
    assert abrupt.update(gap, 0.0, 0.0, 0.0) > 0.1
