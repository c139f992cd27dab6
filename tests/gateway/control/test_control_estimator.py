"""CountsEstimator: angle/velocity/acceleration from encoder counts (SPEC §1.1, §3)."""

from __future__ import annotations

import math

import pytest

from gateway.control.estimator import CountsEstimator, lowpass_coefficient
from gateway.rig.base import COUNTS_PER_MOTOR_REV

N = 66.0
RAD_PER_COUNT = 2 * math.pi / (COUNTS_PER_MOTOR_REV * N)


def _feed(est: CountsEstimator, omega_rad_s: float, ticks: int, dt: float = 1e-3) -> None:
    for k in range(ticks):
        est.update(math.floor(omega_rad_s * k * dt / RAD_PER_COUNT))


def test_angle_is_counts_over_resolution() -> None:
    est = CountsEstimator(N)
    theta, omega, accel = est.update(135_168)  # one handle revolution at 66:1
    assert theta == pytest.approx(2 * math.pi)
    assert omega == 0.0 and accel == 0.0


def test_constant_speed_velocity_converges_and_accel_stays_quiet() -> None:
    est = CountsEstimator(N)
    omega_true = math.radians(100.0)  # 100 °/s, [LI] §3.3.4B speed
    _feed(est, omega_true, 500)
    assert est.omega_rad_s == pytest.approx(omega_true, abs=0.03)
    # Quantisation must not look like acceleration (500 °/s² limit, SPEC §3).
    worst = 0.0
    for k in range(500, 1500):
        _, _, a = est.update(math.floor(omega_true * k * 1e-3 / RAD_PER_COUNT))
        worst = max(worst, abs(a))
    assert math.degrees(worst) < 150.0


def test_slow_speed_below_one_count_per_tick() -> None:
    est = CountsEstimator(N)
    omega_true = 0.3 * RAD_PER_COUNT / 1e-3  # 0.3 counts per ms
    _feed(est, omega_true, 3000)
    assert est.omega_rad_s == pytest.approx(omega_true, abs=0.03)


def test_acceleration_of_a_ramp() -> None:
    est = CountsEstimator(N)
    acc = math.radians(1000.0)  # 1000 °/s²
    for k in range(400):
        t = k * 1e-3
        est.update(math.floor(0.5 * acc * t * t / RAD_PER_COUNT))
    assert est.accel_rad_s2 == pytest.approx(acc, rel=0.05)


def test_wrapping_counter_is_unwrapped() -> None:
    mod = 1 << 16
    est = CountsEstimator(N, counts_modulus=mod)
    start = mod - 100
    for k in range(300):
        est.update((start + 10 * k) % mod)
    assert est.theta_rad == pytest.approx((start + 10 * 299) * RAD_PER_COUNT)
    assert est.omega_rad_s == pytest.approx(10 * RAD_PER_COUNT / 1e-3, rel=0.01)


def test_reset_forgets_velocity() -> None:
    est = CountsEstimator(N)
    _feed(est, 1.0, 100)
    est.reset()
    _, omega, accel = est.update(12345)
    assert omega == 0.0 and accel == 0.0


@pytest.mark.parametrize(
    "kwargs",
    [
        {"gear_ratio": 0.0},
        {"gear_ratio": 66.0, "dt_s": 0.0},
        {"gear_ratio": 66.0, "accel_window_s": 1e-4},
        {"gear_ratio": 66.0, "counts_modulus": 0},
    ],
)
def test_bad_configuration_rejected(kwargs: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        CountsEstimator(**kwargs)  # type: ignore[arg-type]


def test_lowpass_coefficient_edges() -> None:
    assert lowpass_coefficient(0.0, 1e-3) == 1.0
    assert 0.0 < lowpass_coefficient(100.0, 1e-3) < 1.0
