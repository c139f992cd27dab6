"""Per-task metrics (SPEC §7): hand-computed cases, properties, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from training import metrics as M
from training.reference import Reference, generate_reference
from training.schemas import TaskParameters

REF: Reference = generate_reference(TaskParameters())
D = REF.band_width_rad

#: The per-task metrics every scored task reports, written out by hand (not read from
#: training.catalogue, which this list checks); tests/training/test_cli.py uses it too.
TASK_METRIC_KEYS = (
    "score",
    "theta_bar_deg",
    "theta_sd_deg",
    "omega_sd_dps",
    "theta_md_deg",
    "omega_md_dps",
    "max_gap_deg",
    "max_gap_dps",
    "rom_deg",
    "travel_deg",
    "efficiency_index",
)


def run(theta_s: np.ndarray, omega_s: np.ndarray | None = None, **kw: object) -> M.TaskMetrics:
    w = REF.omega_ref_rad_s if omega_s is None else omega_s
    return M.compute_task_metrics(
        REF.t_s, REF.theta_ref_rad, REF.omega_ref_rad_s, theta_s, theta_s, w, w, D, **kw
    )


def test_exact_trace_scores_100() -> None:
    m = run(REF.theta_ref_rad.copy())
    assert m.score == 100.0
    assert m.theta_bar_rad == 0.0 and m.theta_sd_rad == 0.0
    assert m.omega_sd_rad_s == 0.0 and m.theta_md_rad == 0.0 and m.omega_md_rad_s == 0.0
    assert m.max_gap_rad == 0.0


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_offset_two_thirds_d_scores_60(sign: float) -> None:
    off = 2.0 * D / 3.0
    m = run(REF.theta_ref_rad + sign * off)
    assert m.score == 60.0  # exactly (SPEC §7: 60 = pass)
    assert M.score(np.zeros(1000), np.full(1000, sign * off), D) == 60.0
    assert m.theta_bar_rad == pytest.approx(2 * D / 3 - D / 2, rel=1e-9)
    assert m.theta_sd_rad == pytest.approx(2 * D / 3 - D / 2, rel=1e-9)
    delta = M.band_error(REF.theta_ref_rad + sign * off, REF.theta_upper_rad, REF.theta_lower_rad)
    np.testing.assert_allclose(delta, 2 * D / 3 - D / 2, rtol=1e-9)


@pytest.mark.parametrize("frac", [0.0, 0.1, 0.25, 0.49])
def test_offset_inside_band_gives_zero_band_error(frac: float) -> None:
    m = run(REF.theta_ref_rad + frac * D)
    assert m.theta_bar_rad == 0.0 and m.theta_sd_rad == 0.0
    assert m.score == pytest.approx(100.0 - 60.0 * frac, abs=1e-9)


def test_score_clamps() -> None:
    assert run(REF.theta_ref_rad + 10 * D).score == 0.0
    assert M.score([0.0, 0.0], [1.0, 1.0], 0.01) == 0.0


def test_public_functions_match_compute() -> None:
    rng = np.random.default_rng(3)
    th = REF.theta_ref_rad + 0.02 * rng.standard_normal(len(REF))
    w = REF.omega_ref_rad_s + 0.05 * rng.standard_normal(len(REF))
    th1 = th + 0.001 * rng.standard_normal(len(REF))
    w1 = w + 0.002
    m = M.compute_task_metrics(REF.t_s, REF.theta_ref_rad, REF.omega_ref_rad_s, th1, th, w1, w, D)
    delta = M.band_error(th, REF.theta_upper_rad, REF.theta_lower_rad)
    assert m.score == pytest.approx(M.score(REF.theta_ref_rad, th, D), rel=1e-12)
    assert m.theta_bar_rad == pytest.approx(M.mean_band_error(delta), rel=1e-9)
    assert m.theta_sd_rad == pytest.approx(M.band_rms_error(delta), rel=1e-9)
    assert m.omega_sd_rad_s == pytest.approx(M.velocity_rms_error(REF.omega_ref_rad_s, w))
    assert m.theta_md_rad == pytest.approx(
        M.position_mean_deviation(REF.theta_ref_rad, th, REF.omega_ref_rad_s)
    )
    assert m.omega_md_rad_s == pytest.approx(M.velocity_mean_deviation(REF.omega_ref_rad_s, w))
    assert m.max_gap_rad == pytest.approx(M.max_tracking_gap(th1, th))
    assert m.max_gap_rad_s == pytest.approx(0.002)
    assert m.rom_rad == pytest.approx(M.range_of_motion(th))
    assert m.travel_rad == pytest.approx(M.travel_distance(th))
    assert m.efficiency_index == pytest.approx(
        M.efficiency_index(th1, th, REF.theta_ref_rad, w), rel=1e-12
    )
    # side 1 swaps the roles
    m1 = M.compute_task_metrics(
        REF.t_s, REF.theta_ref_rad, REF.omega_ref_rad_s, th1, th, w1, w, D, measured_side=1
    )
    assert m1.score == pytest.approx(M.score(REF.theta_ref_rad, th1, D))


def test_hand_computed_small_cases() -> None:
    # θ_MD uses cos α with α = arctan(ω_ref in rad/s)
    assert M.position_mean_deviation([0.0, 0.0], [0.1, -0.1], [1.0, 0.0]) == pytest.approx(
        (0.1 * math.cos(math.pi / 4) + 0.1) / 2
    )
    assert M.travel_distance([0.0, 1.0, 0.5, 2.0]) == pytest.approx(3.0)
    assert M.range_of_motion([0.0, 1.0, -0.5, 2.0]) == pytest.approx(2.5)
    assert M.velocity_rms_error([0.0, 0.0], [3.0, 4.0]) == pytest.approx(math.sqrt(12.5))
    # δθ: above, below, inside
    np.testing.assert_allclose(
        M.band_error([3.0, -3.0, 0.5], [1.0, 1.0, 1.0], [-1.0, -1.0, -1.0]), [2.0, 2.0, 0.0]
    )
    # EI: identical sides on target while moving fast → 1; at rest → ~0
    assert M.efficiency_index([0, 1.0], [0, 1.0], [0, 1.0], [1.0, 1.0]) == pytest.approx(1.0)
    assert M.efficiency_index([0, 1.0], [0, 1.0], [0, 1.0], [0.0, 0.0]) < 0.01


def test_efficiency_index_in_unit_interval_and_decreasing_with_gap() -> None:
    th = REF.theta_ref_rad
    w = REF.omega_ref_rad_s
    ei0 = M.efficiency_index(th, th, th, w)
    ei1 = M.efficiency_index(th + 0.3, th, th, w)
    ei2 = M.efficiency_index(th + 0.6, th, th, w)
    assert 0.0 < ei2 < ei1 < ei0 <= 1.0


def test_to_dict_keys_and_degrees() -> None:
    m = run(REF.theta_ref_rad + math.radians(1.0))
    d = m.to_dict()
    for k in TASK_METRIC_KEYS:
        assert k in d and isinstance(d[k], float) and math.isfinite(d[k])
    assert "force_sensing_coefficient" not in d
    assert d["theta_rms_deg"] == pytest.approx(1.0)
    assert d["rom_deg"] == pytest.approx(75.0)
    assert d["band_width_deg"] == pytest.approx(4.0)


def test_torque_channels() -> None:
    n = len(REF)
    rng = np.random.default_rng(5)
    tout = np.linspace(0.0, 1.0, n)
    tin = 0.665 + 1.626 * tout + 0.001 * rng.standard_normal(n)
    w = np.full(n, math.radians(100.0))
    cur = np.full(n, 1.0)
    duty = np.full(n, 0.05)
    th = REF.theta_ref_rad
    m = M.compute_task_metrics(
        REF.t_s,
        th,
        REF.omega_ref_rad_s,
        th,
        th,
        w,
        w,
        D,
        torques={"torque_in_nm": tin, "torque_out_nm": tout, "current_a": cur, "duty": duty},
    )
    assert m.force_sensing_coefficient == pytest.approx(1.626, rel=1e-3)
    # η_E = (kE·N·ω·i − α·U·i)/(kE·N·ω·i)
    p_m = 0.0199 * 66 * math.radians(100.0)
    assert m.eta_e_pct == pytest.approx((p_m - 0.6) / p_m * 100)
    # η_sys = P_out/(P_in + P_sup)
    expected = np.mean(tout * w) / (np.mean(tin * w) + 0.6) * 100
    assert m.eta_sys_pct == pytest.approx(expected)
    d = m.to_dict()
    assert {"force_sensing_coefficient", "eta_e_pct", "eta_sys_pct"} <= set(d)


def test_force_sensing_undefined_when_output_constant() -> None:
    assert M.force_sensing_coefficient([1.0, 2.0, 3.0], [0.5, 0.5, 0.5]) is None


def test_force_sensing_ignores_offsets() -> None:
    tout = np.array([0.0, 0.1, 0.3, 0.6])
    assert M.force_sensing_coefficient(0.048 + 1.445 * tout, tout + 0.032) == pytest.approx(1.445)


# --------------------------------------------------------------------------- bad input


def _args(n: int = 10) -> list[np.ndarray]:
    t = np.arange(n) / 1000.0
    z = np.zeros(n)
    return [t, z.copy(), z.copy(), z.copy(), z.copy(), z.copy(), z.copy()]


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
@pytest.mark.parametrize("which", range(7))
def test_non_finite_samples_raise(bad: float, which: int) -> None:
    a = _args()
    a[which][3] = bad
    with pytest.raises(ValueError, match="NaN or infinite"):
        M.compute_task_metrics(*a, 0.07)


def test_mismatched_lengths_raise() -> None:
    a = _args()
    a[4] = np.zeros(9)
    with pytest.raises(ValueError, match="mismatched lengths"):
        M.compute_task_metrics(*a, 0.07)


def test_non_increasing_time_raises() -> None:
    a = _args()
    a[0][5] = a[0][4]
    with pytest.raises(ValueError, match="strictly increasing"):
        M.compute_task_metrics(*a, 0.07)


def test_empty_raises() -> None:
    with pytest.raises(ValueError, match="empty"):
        M.compute_task_metrics(*[np.zeros(0)] * 7, 0.07)
    with pytest.raises(ValueError, match="empty"):
        M.score([], [], 0.07)


@pytest.mark.parametrize("d", [0.0, -0.1, float("nan"), float("inf")])
def test_bad_band_width_raises(d: float) -> None:
    with pytest.raises(ValueError, match="band width"):
        M.compute_task_metrics(*_args(), d)
    with pytest.raises(ValueError, match="band width"):
        M.score([0.0], [0.0], d)


def test_bad_measured_side() -> None:
    with pytest.raises(ValueError, match="measured_side"):
        M.compute_task_metrics(*_args(), 0.07, measured_side=3)


def test_huge_finite_values_do_not_overflow() -> None:
    a = _args()
    a[4] = np.full(10, 1e200)
    m = M.compute_task_metrics(*a, 0.07)
    assert m.score == 0.0
    assert math.isfinite(m.theta_sd_rad) and m.theta_sd_rad == pytest.approx(1e200)


# --------------------------------------------------------------------------- properties

finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)


@settings(max_examples=60, deadline=None)
@given(
    err=hnp.arrays(np.float64, st.integers(2, 200), elements=finite),
    k=st.floats(1.0, 10.0),
    d=st.floats(1e-3, 10.0),
)
def test_score_never_increases_when_error_grows(err: np.ndarray, k: float, d: float) -> None:
    ref = np.zeros(err.shape[0])
    s1 = M.score(ref, err, d)
    s2 = M.score(ref, err * k, d)
    assert 0.0 <= s2 <= s1 <= 100.0


@settings(max_examples=60, deadline=None)
@given(
    data=st.data(),
    n=st.integers(2, 300),
    d=st.floats(1e-3, 1.0),
)
def test_band_error_zero_inside_band(data: st.DataObject, n: int, d: float) -> None:
    ref = data.draw(hnp.arrays(np.float64, n, elements=st.floats(-3.0, 3.0)))
    u = data.draw(hnp.arrays(np.float64, n, elements=st.floats(-0.4999, 0.4999)))
    theta = ref + u * d
    t = np.arange(n) / 1000.0
    z = np.zeros(n)
    m = M.compute_task_metrics(t, ref, z, theta, theta, z, z, d)
    assert m.theta_bar_rad == 0.0 and m.theta_sd_rad == 0.0
    assert np.all(M.band_error(theta, ref + d / 2, ref - d / 2) == 0.0)


@settings(max_examples=60, deadline=None)
@given(
    data=st.data(),
    n=st.integers(2, 300),
    d=st.floats(1e-6, 1e3),
    side=st.sampled_from([1, 2]),
)
def test_metrics_finite_for_finite_input(data: st.DataObject, n: int, d: float, side: int) -> None:
    big = st.floats(-1e150, 1e150, allow_nan=False, allow_infinity=False)
    arrays = [data.draw(hnp.arrays(np.float64, n, elements=big)) for _ in range(6)]
    t = np.cumsum(data.draw(hnp.arrays(np.float64, n, elements=st.floats(1e-4, 1.0))))
    if not np.all(np.diff(t) > 0):
        return
    m = M.compute_task_metrics(t, *arrays, d, measured_side=side)
    values = m.to_dict()
    assert all(v is None or math.isfinite(v) for v in values.values())
    assert 0.0 <= m.score <= 100.0
    assert 0.0 <= m.efficiency_index <= 1.0
