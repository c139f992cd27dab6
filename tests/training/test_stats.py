"""Analytics and statistics (SPEC §7): brute force, scipy cross-checks, paper values."""

from __future__ import annotations

import itertools
import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats as sst

from training import stats as S

# [KIM] Table III, Fugl-Meyer difference (%):
# bilateral S15 S10 S13 S6 S5, unilateral S11 S2 S1 S3 S8
KIM_BILATERAL = [10.7, 13.8, 31.3, 17.4, 11.5]
KIM_UNILATERAL = [26.3, 13.9, 16.7, 26.3, 7.4]


def brute_force_rank_sum(a: list[float], b: list[float]) -> tuple[float, Fraction, Fraction]:
    """Enumerate every split of the pooled midranks: (W, P(W' <= W), P(W' >= W))."""
    pooled = np.concatenate([a, b])
    ranks = sst.rankdata(pooled)  # midranks
    w = Fraction(float(ranks[: len(a)].sum()))
    le = ge = total = 0
    for idx in itertools.combinations(range(len(pooled)), len(a)):
        s = Fraction(float(ranks[list(idx)].sum()))
        total += 1
        le += s <= w
        ge += s >= w
    return float(w), Fraction(le, total), Fraction(ge, total)


def test_kim_table_iii_p_value() -> None:
    res = S.rank_sum_test(KIM_BILATERAL, KIM_UNILATERAL)
    assert res.exact
    assert round(res.pvalue, 4) == 0.7937  # [KIM] §VI
    assert res.pvalue == pytest.approx(200 / 252)
    assert res.statistic == 26.0
    # symmetric in the order of the groups (two-sided)
    assert S.rank_sum_test(KIM_UNILATERAL, KIM_BILATERAL).pvalue == pytest.approx(res.pvalue)


def test_kim_table_iii_against_brute_force() -> None:
    w, le, ge = brute_force_rank_sum(KIM_BILATERAL, KIM_UNILATERAL)
    assert w == 26.0
    assert S.rank_sum_test(KIM_BILATERAL, KIM_UNILATERAL).pvalue == pytest.approx(
        float(min(Fraction(1), 2 * min(le, ge)))
    )


@settings(max_examples=40, deadline=None)
@given(
    a=st.lists(st.integers(0, 6), min_size=1, max_size=6),
    b=st.lists(st.integers(0, 6), min_size=1, max_size=6),
)
def test_rank_sum_matches_brute_force_with_ties(a: list[int], b: list[int]) -> None:
    fa = [float(x) for x in a]
    fb = [float(x) for x in b]
    w, le, ge = brute_force_rank_sum(fa, fb)
    two = S.rank_sum_test(fa, fb)
    assert two.exact and two.statistic == w
    assert two.pvalue == pytest.approx(float(min(Fraction(1), 2 * min(le, ge))), abs=1e-12)
    assert S.rank_sum_test(fa, fb, alternative="less").pvalue == pytest.approx(float(le))
    assert S.rank_sum_test(fa, fb, alternative="greater").pvalue == pytest.approx(float(ge))


def test_rank_sum_distribution_equals_enumeration() -> None:
    ranks = sst.rankdata([1, 1, 2, 3, 3, 3, 5, 8, 8, 9])
    sums, counts = S.rank_sum_distribution(ranks, 4)
    brute: dict[float, int] = {}
    for idx in itertools.combinations(range(10), 4):
        s = float(ranks[list(idx)].sum())
        brute[s] = brute.get(s, 0) + 1
    assert dict(zip(sums.tolist(), counts.tolist(), strict=True)) == brute
    assert int(counts.sum()) == math.comb(10, 4)


def test_rank_sum_without_ties_matches_scipy_exact() -> None:
    rng = np.random.default_rng(7)
    for _ in range(10):
        a = rng.standard_normal(rng.integers(2, 9))
        b = rng.standard_normal(rng.integers(2, 9))
        ours = S.rank_sum_test(a, b)
        ref = sst.mannwhitneyu(a, b, method="exact")
        assert ours.pvalue == pytest.approx(ref.pvalue, rel=1e-12)


def test_scipy_exact_is_not_exact_with_ties_but_ours_is() -> None:
    """scipy's 'exact' ignores ties; ours equals the enumeration."""
    a = [1.0, 2.0, 2.0, 3.0, 3.0]
    b = [2.0, 3.0, 3.0, 4.0, 4.0, 5.0]
    _, le, ge = brute_force_rank_sum(a, b)
    truth = float(min(Fraction(1), 2 * min(le, ge)))
    assert S.rank_sum_test(a, b).pvalue == pytest.approx(truth, abs=1e-12)
    assert abs(sst.mannwhitneyu(a, b, method="exact").pvalue - truth) > 1e-3


def test_rank_sum_asymptotic_matches_scipy() -> None:
    rng = np.random.default_rng(8)
    a = rng.integers(0, 10, 40).astype(float)
    b = rng.integers(2, 12, 35).astype(float)
    ours = S.rank_sum_test(a, b)
    assert not ours.exact and ours.z is not None
    ref = sst.mannwhitneyu(a, b, method="asymptotic", use_continuity=True)
    assert ours.pvalue == pytest.approx(ref.pvalue, rel=1e-9)
    forced = S.rank_sum_test(a[:20], b[:20], method="asymptotic")
    ref2 = sst.mannwhitneyu(a[:20], b[:20], method="asymptotic")
    assert forced.pvalue == pytest.approx(ref2.pvalue, rel=1e-9)


def test_rank_sum_all_tied() -> None:
    res = S.rank_sum_test([1.0, 1.0], [1.0, 1.0, 1.0])
    assert res.pvalue == 1.0


@pytest.mark.parametrize(
    ("a", "b", "needle"),
    [
        ([], [1.0], "at least 1"),
        ([1.0, float("nan")], [1.0], "NaN"),
        ([1.0], [float("inf")], "NaN or infinite"),
    ],
)
def test_rank_sum_bad_input(a: list[float], b: list[float], needle: str) -> None:
    with pytest.raises(ValueError, match=needle):
        S.rank_sum_test(a, b)


def test_rank_sum_exact_size_limit() -> None:
    with pytest.raises(ValueError, match="exact"):
        S.rank_sum_test(np.arange(40.0), np.arange(40.0), method="exact")


# --------------------------------------------------------------------------- paired


def test_paired_t_matches_scipy() -> None:
    rng = np.random.default_rng(1)
    first = rng.normal(1.0, 0.3, 11)
    last = first - rng.normal(0.2, 0.2, 11)
    ours = S.paired_test(first, last)
    ref = sst.ttest_rel(last, first)
    assert ours.statistic == pytest.approx(ref.statistic)
    assert ours.pvalue == pytest.approx(ref.pvalue)
    assert ours.mean_difference == pytest.approx(float(np.mean(last - first)))
    assert ours.df == 10
    sr = S.paired_test(first, last, method="signed-rank")
    assert sr.pvalue == pytest.approx(sst.wilcoxon(last, first).pvalue)


def test_paired_bad_input() -> None:
    with pytest.raises(ValueError, match="pair up"):
        S.paired_test([1.0, 2.0, 3.0], [1.0, 2.0])
    with pytest.raises(ValueError, match="zero variance"):
        S.paired_test([1.0, 2.0, 3.0], [2.0, 3.0, 4.0])
    with pytest.raises(ValueError, match="at least 2"):
        S.paired_test([1.0], [2.0])


# --------------------------------------------------------------------------- Hotelling


def test_hotelling_one_sample_reduces_to_t_squared() -> None:
    rng = np.random.default_rng(2)
    x = rng.normal(0.3, 1.0, 12)
    res = S.hotelling_t2_one_sample(x[:, None], [0.0])
    t = sst.ttest_1samp(x, 0.0)
    assert res.statistic == pytest.approx(t.statistic**2)
    assert res.pvalue == pytest.approx(t.pvalue)
    assert (res.df1, res.df2) == (1, 11)


def test_hotelling_two_sample_reduces_to_pooled_t() -> None:
    rng = np.random.default_rng(3)
    x = rng.normal(0.0, 1.0, 9)
    y = rng.normal(0.8, 1.0, 7)
    res = S.hotelling_t2_two_sample(x[:, None], y[:, None])
    t = sst.ttest_ind(x, y, equal_var=True)
    assert res.statistic == pytest.approx(t.statistic**2)
    assert res.pvalue == pytest.approx(t.pvalue)


def test_hotelling_one_sample_formula_and_invariance() -> None:
    rng = np.random.default_rng(4)
    x = rng.normal([0.35, 0.87, 3.77], [0.1, 0.2, 0.5], size=(11, 3))
    mu0 = np.array([0.3, 0.8, 3.6])
    res = S.hotelling_t2_one_sample(x, mu0)
    d = x.mean(0) - mu0
    t2 = 11 * d @ np.linalg.inv(np.cov(x, rowvar=False)) @ d
    assert res.statistic == pytest.approx(t2)
    f = (11 - 3) / (3 * 10) * t2
    assert res.f == pytest.approx(f)
    assert res.pvalue == pytest.approx(sst.f.sf(f, 3, 8))
    # invariant to a non-singular affine change of variables (degrees vs radians)
    a = np.diag([math.pi / 180, math.pi / 180, 2.0])
    res2 = S.hotelling_t2_one_sample(x @ a, mu0 @ a)
    assert res2.statistic == pytest.approx(res.statistic)


def test_hotelling_paired_is_one_sample_on_differences() -> None:
    rng = np.random.default_rng(5)
    first = rng.normal([0.35, 0.87, 3.77], 0.2, size=(11, 3))
    last = first - rng.normal([0.17, 0.31, 0.2], 0.1, size=(11, 3))
    res = S.hotelling_t2_paired(first, last)
    assert res.statistic == pytest.approx(S.hotelling_t2_one_sample(last - first).statistic)
    assert res.pvalue < S.ALPHA


def test_hotelling_two_sample_formula() -> None:
    rng = np.random.default_rng(6)
    x = rng.normal(0.0, 1.0, (8, 3))
    y = rng.normal(0.5, 1.0, (10, 3))
    res = S.hotelling_t2_two_sample(x, y)
    sp = (7 * np.cov(x, rowvar=False) + 9 * np.cov(y, rowvar=False)) / 16
    d = x.mean(0) - y.mean(0)
    t2 = 8 * 10 / 18 * d @ np.linalg.solve(sp, d)
    assert res.statistic == pytest.approx(t2)
    assert (res.df1, res.df2) == (3, 14)
    assert res.pvalue == pytest.approx(sst.f.sf(14 / (3 * 16) * t2, 3, 14))


def test_hotelling_bad_input() -> None:
    with pytest.raises(ValueError, match="more observations"):
        S.hotelling_t2_one_sample(np.ones((3, 3)))
    with pytest.raises(ValueError, match="singular"):
        S.hotelling_t2_one_sample(np.ones((6, 3)))
    with pytest.raises(ValueError, match="NaN"):
        S.hotelling_t2_one_sample(np.array([[1.0, np.nan], [2, 3], [4, 5], [6, 8]]))
    with pytest.raises(ValueError, match="same variables"):
        S.hotelling_t2_two_sample(np.ones((4, 2)), np.ones((4, 3)))


# --------------------------------------------------------------------------- progress


def test_first_order_fit_and_relative_improvement() -> None:
    sessions = np.arange(1, 13)
    values = 2.0 + 0.25 * sessions + np.random.default_rng(0).normal(0, 0.01, 12)
    fit = S.first_order_fit(values)
    slope, intercept = np.polyfit(sessions, values, 1)
    assert fit.slope == pytest.approx(slope) and fit.intercept == pytest.approx(intercept)
    x1, x12 = fit.predict(1), fit.predict(12)
    assert S.relative_improvement(values) == pytest.approx((x12 - x1) / x1 * 100)  # [KIM] Eq. 15
    # exact line: X(1) = 2.25, X(12) = 5 → I = 122.2 %
    assert S.relative_improvement(2.0 + 0.25 * sessions) == pytest.approx(275 / 2.25)
    # missing sessions (a subject stopped at 8): sessions given explicitly
    assert S.relative_improvement([1.0, 2.0, 3.0], [1, 4, 8]) > 0


def test_progress_bad_input() -> None:
    with pytest.raises(ValueError, match="at least 2"):
        S.first_order_fit([1.0])
    with pytest.raises(ValueError, match="distinct"):
        S.first_order_fit([1.0, 2.0], [3, 3])
    with pytest.raises(ValueError, match="undefined"):
        S.relative_improvement([0.0, 0.0, 0.0])
    assert S.session_scalar([1.0, 2.0, 3.0]) == 2.0


# --------------------------------------------------------------------------- phase change

# [LI] Table VI: mean first, mean last, "Change" (= first − last) per mode
LI_TABLE_VI = {
    "active-resisted": {
        "theta_bar_deg": (0.3536, 0.1841, 0.1695),
        "theta_sd_deg": (0.8670, 0.5591, 0.3079),
        "omega_sd_dps": (3.7727, 3.5612, 0.2115),
    },
    "active-assisted": {
        "theta_bar_deg": (0.3334, 0.1957, 0.1377),
        "theta_sd_deg": (0.7956, 0.5664, 0.2292),
        "omega_sd_dps": (3.6275, 3.5681, 0.0594),
    },
}


@pytest.mark.parametrize("mode", list(LI_TABLE_VI))
def test_phase_change_matches_li_table_vi(mode: str) -> None:
    rows = LI_TABLE_VI[mode]
    first = {k: v[0] for k, v in rows.items()}
    last = {k: v[1] for k, v in rows.items()}
    change = S.phase_change(first, last)
    for k, (_, _, reduction) in rows.items():
        assert change[k] == pytest.approx(-reduction, abs=1e-9)  # ours is last − first
    summary = S.phase_change_summary([first, first], [last, last])
    assert summary.change_mean == pytest.approx(change)
    assert summary.first_mean == pytest.approx(first) and summary.n == 2


def test_phase_change_from_task_metrics() -> None:
    from training.metrics import TaskMetrics, compute_task_metrics
    from training.reference import generate_reference
    from training.schemas import TaskParameters

    ref = generate_reference(TaskParameters())
    d = ref.band_width_rad

    def m(offset: float) -> TaskMetrics:
        th = ref.theta_ref_rad + offset
        w = ref.omega_ref_rad_s
        return compute_task_metrics(ref.t_s, ref.theta_ref_rad, w, th, th, w, w, d)

    change = S.phase_change(m(d), m(0.0))
    assert change["theta_bar_deg"] == pytest.approx(-math.degrees(d / 2))
    with pytest.raises(ValueError, match="missing"):
        S.phase_change({"theta_bar_deg": 1.0}, {"theta_bar_deg": 2.0, "theta_sd_deg": 1.0})
