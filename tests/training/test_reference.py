"""Reference generator and task parameters (SPEC §5)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from training.reference import generate_reference, generate_task_set
from training.schemas import TaskParameters

DEFAULT = TaskParameters()


def test_defaults_match_contract() -> None:
    p = TaskParameters()
    assert p.speed_dps == 8.0
    assert p.peaks_deg == [60.0, 75.0, 50.0]
    assert p.band_width_deg == 4.0
    assert p.base_angle_deg == 0.0
    assert p.duration_s == 70.0
    assert p.lead_in_s == 2.0
    assert p.min_dwell_s == 1.0
    assert p.corner_blend_s == 0.0
    # 70 − 2 − 2·(60+75+50)/8 = 21.75 s for 6 dwells
    assert p.dwell_s == pytest.approx(3.625)


def test_extra_fields_forbidden() -> None:
    with pytest.raises(ValidationError):
        TaskParameters.model_validate({"speed_dps": 8, "sped": 9})


def test_shape_and_units() -> None:
    ref = generate_reference(DEFAULT)
    assert len(ref) == 70_000
    for a in (
        ref.t_s,
        ref.theta_ref_rad,
        ref.omega_ref_rad_s,
        ref.theta_upper_rad,
        ref.theta_lower_rad,
        ref.alpha_rad,
    ):
        assert a.dtype == np.float64 and a.shape == (70_000,)
        assert not a.flags.writeable
    assert ref.t_s[1] - ref.t_s[0] == pytest.approx(1e-3)
    assert ref.band_width_rad == pytest.approx(math.radians(4.0))
    assert np.rad2deg(ref.theta_ref_rad).max() == pytest.approx(75.0)
    assert np.rad2deg(ref.theta_ref_rad).min() == pytest.approx(0.0)
    assert np.abs(np.rad2deg(ref.omega_ref_rad_s)).max() == pytest.approx(8.0)


def test_exact_piecewise_values() -> None:
    ref = generate_reference(DEFAULT)
    deg = np.rad2deg(ref.theta_ref_rad)
    # lead-in at base
    assert np.all(deg[:2000] == 0.0)
    # first rise: 2 s .. 9.5 s at 8 °/s; t = 5 s → 24°
    assert deg[5000] == pytest.approx(24.0, abs=1e-12)
    # peak 60 reached at 9.5 s, dwell 3.625 s
    assert deg[9500] == pytest.approx(60.0, abs=1e-12)
    assert deg[13000] == pytest.approx(60.0, abs=1e-12)
    # the last sample lies in the final dwell at base
    assert deg[-1] == pytest.approx(0.0, abs=1e-12)
    # knots: lead-in, then rise/dwell/fall/dwell per period, ending at the duration
    assert ref.knots_s[:4] == pytest.approx((0.0, 2.0, 9.5, 13.125))
    assert ref.knots_s[-1] == 70.0


def test_band_and_alpha() -> None:
    ref = generate_reference(DEFAULT)
    d = ref.band_width_rad
    np.testing.assert_allclose(ref.theta_upper_rad - ref.theta_ref_rad, d / 2, rtol=1e-12)
    np.testing.assert_allclose(ref.theta_ref_rad - ref.theta_lower_rad, d / 2, rtol=1e-12)
    np.testing.assert_allclose(ref.alpha_rad, np.arctan(ref.omega_ref_rad_s))
    # α = arctan(8 °/s in rad/s) ≈ 7.95° on the ramps
    assert np.rad2deg(ref.alpha_rad).max() == pytest.approx(
        math.degrees(math.atan(math.radians(8)))
    )


def test_velocity_is_derivative_of_position() -> None:
    ref = generate_reference(DEFAULT)
    fd = np.diff(ref.theta_ref_rad) * 1000.0
    # exact on every sample pair inside a segment (corners give one-sample steps)
    inside = np.diff(ref.omega_ref_rad_s) == 0
    np.testing.assert_allclose(fd[inside], ref.omega_ref_rad_s[:-1][inside], atol=1e-9)


def test_no_drift_over_long_task() -> None:
    """A 1-hour task: every sample equals the closed form, nothing accumulates."""
    peaks = [40.0, 55.0, 45.0] * 40
    p = TaskParameters(peaks_deg=peaks, duration_s=3600.0, speed_dps=8.0)
    ref = generate_reference(p)
    assert len(ref) == 3_600_000
    deg = np.rad2deg(ref.theta_ref_rad)
    # the last period returns exactly to the base and every peak is reached exactly
    assert deg[-1] == pytest.approx(0.0, abs=1e-9)
    assert deg.max() == pytest.approx(55.0, abs=1e-9)
    knots = np.asarray(ref.knots_s)
    # the fall of the final period ends at knots[-2]; the value there is the base
    i = math.ceil(knots[-2] * 1000.0)
    assert deg[i] == pytest.approx(0.0, abs=1e-9)
    assert ref.t_s[-1] == pytest.approx(3599.999, abs=1e-9)


def test_corner_blend_is_smooth_and_local() -> None:
    sharp = generate_reference(DEFAULT)
    p = TaskParameters(corner_blend_s=0.5)
    ref = generate_reference(p)
    v = math.radians(8.0)
    # velocity changes by at most v·dt/τ per sample (no steps)
    assert np.abs(np.diff(ref.omega_ref_rad_s)).max() <= v * 1e-3 / 0.5 * (1 + 1e-9)
    # the blend moves the curve by at most Δv·τ/8 at the corner
    assert np.abs(ref.theta_ref_rad - sharp.theta_ref_rad).max() == pytest.approx(v * 0.5 / 8)
    # away from the corners it is the exact trapezoid
    assert ref.theta_ref_rad[5000] == sharp.theta_ref_rad[5000]
    # the blend keeps position continuous and consistent with its velocity
    fd = np.diff(ref.theta_ref_rad) * 1000.0
    np.testing.assert_allclose(fd, ref.omega_ref_rad_s[:-1], atol=v * 1e-3 / 0.5)


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"speed_dps": 0.0}, "speed_dps"),
        ({"speed_dps": -1.0}, "speed_dps"),
        ({"band_width_deg": 0.0}, "band_width_deg"),
        ({"band_width_deg": -4.0}, "band_width_deg"),
        ({"duration_s": 20.0}, "too short"),
        ({"peaks_deg": []}, "peaks_deg"),
        ({"peaks_deg": [60.0, float("nan")]}, "finite"),
        ({"speed_dps": float("inf")}, "speed_dps"),
        ({"peaks_deg": [0.0]}, "base_angle_deg"),
        ({"corner_blend_s": 5.0}, "corner_blend_s"),
        ({"lead_in_s": -1.0}, "lead_in_s"),
    ],
)
def test_bad_parameters_raise_value_error(kwargs: dict[str, object], needle: str) -> None:
    with pytest.raises(ValueError, match=needle):
        TaskParameters.model_validate(kwargs)


def test_bad_rate() -> None:
    with pytest.raises(ValueError, match="rate_hz"):
        generate_reference(DEFAULT, rate_hz=0.0)
    with pytest.raises(ValueError, match="rate_hz"):
        generate_reference(DEFAULT, rate_hz=float("nan"))


def test_rom_check() -> None:
    assert DEFAULT.within_rom(0.0, 90.0)
    assert not DEFAULT.within_rom(0.0, 70.0)
    with pytest.raises(ValueError, match=r"peaks_deg\[1\]=75"):
        DEFAULT.check_rom(0.0, 70.0)


def test_task_set_first_last_identical_and_inside_rom() -> None:
    tasks = generate_task_set(DEFAULT, 7, seed=11, rom_min_deg=0.0, rom_max_deg=80.0)
    assert len(tasks) == 7
    assert tasks[0] == tasks[-1] == DEFAULT
    middle = tasks[1:-1]
    assert all(t.peaks_deg != DEFAULT.peaks_deg for t in middle)
    assert len({tuple(t.peaks_deg) for t in middle}) == len(middle)
    for t in tasks:
        assert t.within_rom(0.0, 80.0)
        assert len(t.peaks_deg) == 3
        assert t.dwell_s >= t.min_dwell_s - 1e-9
        assert (t.speed_dps, t.band_width_deg, t.duration_s) == (8.0, 4.0, 70.0)
    # same seed, same set; another seed, another set
    again = generate_task_set(DEFAULT, 7, seed=11, rom_min_deg=0.0, rom_max_deg=80.0)
    assert again == tasks
    other = generate_task_set(DEFAULT, 7, seed=12, rom_min_deg=0.0, rom_max_deg=80.0)
    assert other[1:-1] != tasks[1:-1]


def test_task_set_rejects_base_outside_rom() -> None:
    with pytest.raises(ValueError, match="range of motion"):
        generate_task_set(DEFAULT, 5, seed=1, rom_min_deg=0.0, rom_max_deg=60.0)


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 9),
    rom_max=st.floats(75.0, 140.0),
)
def test_task_set_property(seed: int, n: int, rom_max: float) -> None:
    tasks = generate_task_set(DEFAULT, n, seed=seed, rom_min_deg=-5.0, rom_max_deg=rom_max)
    assert len(tasks) == n
    assert tasks[0] == tasks[-1]
    for t in tasks:
        assert t.within_rom(-5.0, rom_max)
        generate_reference(t, rate_hz=50.0)  # feasible


@settings(max_examples=40, deadline=None)
@given(
    speed=st.floats(2.0, 40.0),
    peaks=st.lists(st.floats(5.0, 90.0), min_size=1, max_size=4),
    extra=st.floats(0.0, 30.0),
    base=st.floats(-10.0, 4.0),
)
def test_reference_property(speed: float, peaks: list[float], extra: float, base: float) -> None:
    need = 2.0 + sum(2 * abs(p - base) / speed for p in peaks) + 2 * len(peaks) * 1.0
    p = TaskParameters(
        speed_dps=speed, peaks_deg=peaks, base_angle_deg=base, duration_s=need + extra
    )
    ref = generate_reference(p, rate_hz=200.0)
    deg = np.rad2deg(ref.theta_ref_rad)
    assert np.isfinite(deg).all()
    assert deg.max() <= max(peaks) + 1e-9
    assert deg.min() >= base - 1e-9
    assert np.abs(np.rad2deg(ref.omega_ref_rad_s)).max() <= speed * (1 + 1e-12)
    assert p.dwell_s >= 1.0 - 1e-9
