"""Across-task and across-session analytics (SPEC §7 "Across tasks and sessions").

- training effect of a phase: last − first ([LI] Table VI);
- progress: one scalar per session, first-order fit, relative improvement I
  ([KIM] §V, Eq. 15);
- statistics: paired first-vs-last test, exact tie-aware Wilcoxon rank-sum
  ([KIM] §VI), Hotelling's T² one-/two-sample ([LI] §4.1.5 MANOVA1 with two
  levels reduces to it).

Significance level 0.05 (:data:`ALPHA`). All inputs are validated: NaN/inf,
empty or too-small samples raise ValueError naming the problem.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import Literal

import numpy as np
import numpy.typing as npt
from scipy import stats as _st

from . import catalogue
from .metrics import TaskMetrics

__all__ = [
    "ALPHA",
    "PHASE_CHANGE_KEYS",
    "FirstOrderFit",
    "HotellingResult",
    "PairedTestResult",
    "PhaseChangeSummary",
    "RankSumResult",
    "first_order_fit",
    "hotelling_t2_one_sample",
    "hotelling_t2_paired",
    "hotelling_t2_two_sample",
    "paired_test",
    "phase_change",
    "phase_change_summary",
    "rank_sum_distribution",
    "rank_sum_test",
    "relative_improvement",
    "session_scalar",
]

FloatArray = npt.NDArray[np.float64]
Alternative = Literal["two-sided", "less", "greater"]

#: Significance level used throughout (SPEC §7).
ALPHA: float = 0.05

#: Metrics compared first vs last in [LI] Table VI (defined in the metric catalogue).
PHASE_CHANGE_KEYS: tuple[str, ...] = catalogue.PHASE_CHANGE_KEYS

#: Largest total sample size for the exact rank-sum distribution (int64-safe counts).
EXACT_MAX_N: int = 60
#: Default ("auto") switches to the normal approximation above this total size.
AUTO_EXACT_MAX_N: int = 50


def _vec(name: str, x: npt.ArrayLike, min_n: int = 1) -> FloatArray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional, got shape {a.shape}")
    if a.shape[0] < min_n:
        raise ValueError(f"{name} needs at least {min_n} value(s), got {a.shape[0]}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} contains NaN or infinite values")
    return a


def _mat(name: str, x: npt.ArrayLike) -> FloatArray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2:
        raise ValueError(f"{name} must be a 2-D array (n observations × p variables)")
    if a.shape[0] == 0 or a.shape[1] == 0:
        raise ValueError(f"{name} is empty")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} contains NaN or infinite values")
    return a


# --------------------------------------------------------------------------- rank sum


@dataclass(frozen=True)
class RankSumResult:
    """Wilcoxon rank-sum test result.

    ``statistic`` is W = the sum of the midranks of sample ``a`` in the pooled
    sample; ``exact`` tells whether ``pvalue`` is from the exact permutation
    distribution of the midranks (else the tie-corrected normal approximation,
    ``z`` given).
    """

    statistic: float
    pvalue: float
    exact: bool
    n_a: int
    n_b: int
    alternative: str
    z: float | None = None


def rank_sum_distribution(
    midranks: npt.ArrayLike, k: int
) -> tuple[FloatArray, npt.NDArray[np.int64]]:
    """Exact null distribution of the sum of ``k`` of the given midranks.

    Every one of the C(n, k) subsets is equally likely under H0; the count of
    subsets per attainable sum is built by dynamic programming on the doubled
    midranks (integers, since midranks are multiples of 1/2) — the same
    distribution as brute-force enumeration, in O(n·k·Σr) instead of C(n, k).
    Returns (sums, counts) for the sums with non-zero count.
    """
    r = np.asarray(midranks, dtype=np.float64)
    n = r.shape[0]
    if not 0 <= k <= n:
        raise ValueError(f"k={k} must lie in [0, {n}]")
    if n > EXACT_MAX_N:
        raise ValueError(f"exact distribution limited to n <= {EXACT_MAX_N}, got {n}")
    r2 = np.rint(2.0 * r).astype(np.int64)
    if not np.array_equal(r2.astype(np.float64), 2.0 * r) or np.any(r2 < 0):
        raise ValueError("midranks must be non-negative multiples of 1/2")
    total = int(r2.sum())
    ways = np.zeros((k + 1, total + 1), dtype=np.int64)
    ways[0, 0] = 1
    for i, ri in enumerate(r2):
        top = min(k, i + 1)
        # add item i to every subset of size j-1 (use the previous row values)
        if ri == 0:
            ways[1 : top + 1] += ways[0:top].copy()
        else:
            ways[1 : top + 1, ri:] += ways[0:top, : total + 1 - ri].copy()
    counts = ways[k]
    nz = np.flatnonzero(counts)
    return nz.astype(np.float64) / 2.0, counts[nz]


def rank_sum_test(
    a: npt.ArrayLike,
    b: npt.ArrayLike,
    alternative: Alternative = "two-sided",
    method: Literal["auto", "exact", "asymptotic"] = "auto",
) -> RankSumResult:
    """Two-group Wilcoxon rank-sum test, exact for small samples, correct with ties.

    Ties get midranks; the exact p-value is from the permutation distribution of
    those midranks (all C(n_a + n_b, n_a) equally likely splits), as MATLAB's
    ``ranksum`` does for small samples — [KIM] §VI reports p = 0.7937 for its
    Table III. Two-sided p = min(1, 2·min(P(W ≤ w), P(W ≥ w))). ``auto`` is
    exact up to n_a + n_b = 50, else the normal approximation with tie
    correction and continuity correction.
    """
    x = _vec("a", a)
    y = _vec("b", b)
    if alternative not in ("two-sided", "less", "greater"):
        raise ValueError(f"alternative must be two-sided, less or greater, got {alternative!r}")
    na, nb = x.shape[0], y.shape[0]
    n = na + nb
    pooled = np.concatenate((x, y))
    ranks = _st.rankdata(pooled, method="average")
    w = float(ranks[:na].sum())
    if method == "auto":
        exact = n <= AUTO_EXACT_MAX_N
    elif method == "exact":
        if n > EXACT_MAX_N:
            raise ValueError(f"exact rank-sum limited to n_a + n_b <= {EXACT_MAX_N}, got {n}")
        exact = True
    elif method == "asymptotic":
        exact = False
    else:
        raise ValueError(f"method must be auto, exact or asymptotic, got {method!r}")

    if exact:
        sums, counts = rank_sum_distribution(ranks, na)
        total = int(counts.sum())
        w2 = round(2.0 * w)
        s2 = np.rint(2.0 * sums).astype(np.int64)
        le = int(counts[s2 <= w2].sum())
        ge = int(counts[s2 >= w2].sum())
        p_le = Fraction(le, total)
        p_ge = Fraction(ge, total)
        if alternative == "less":
            p = p_le
        elif alternative == "greater":
            p = p_ge
        else:
            p = min(Fraction(1), 2 * min(p_le, p_ge))
        return RankSumResult(w, float(p), True, na, nb, alternative)

    mean = na * (n + 1) / 2.0
    _, tie_counts = np.unique(pooled, return_counts=True)
    tie_term = float(np.sum(tie_counts.astype(np.float64) ** 3 - tie_counts))
    var = na * nb / 12.0 * ((n + 1) - tie_term / (n * (n - 1))) if n > 1 else 0.0
    if var <= 0:
        return RankSumResult(w, 1.0, False, na, nb, alternative, 0.0)
    dev = w - mean
    if alternative == "two-sided":
        z = (dev - math.copysign(0.5, dev)) / math.sqrt(var) if abs(dev) > 0.5 else 0.0
        p_f = min(1.0, 2.0 * float(_st.norm.sf(abs(z))))
    elif alternative == "less":
        z = (dev + 0.5) / math.sqrt(var)
        p_f = float(_st.norm.cdf(z))
    else:
        z = (dev - 0.5) / math.sqrt(var)
        p_f = float(_st.norm.sf(z))
    return RankSumResult(w, p_f, False, na, nb, alternative, z)


# --------------------------------------------------------------------------- paired


@dataclass(frozen=True)
class PairedTestResult:
    """Paired first-vs-last test across subjects (differences are last − first)."""

    statistic: float
    pvalue: float
    n: int
    mean_difference: float
    method: str
    df: float | None = None


def paired_test(
    first: npt.ArrayLike,
    last: npt.ArrayLike,
    method: Literal["t", "signed-rank"] = "t",
    alternative: Alternative = "two-sided",
) -> PairedTestResult:
    """Paired test of last vs first across subjects (SPEC §7).

    ``t``: paired Student t on d = last − first, t = mean(d)/(sd(d)/√n), df = n − 1.
    ``signed-rank``: Wilcoxon signed-rank (scipy; exact for small n without ties).
    Zero-variance differences raise ValueError (the t statistic is undefined).
    """
    f = _vec("first", first, 2)
    la = _vec("last", last, 2)
    if f.shape != la.shape:
        raise ValueError(f"first and last must pair up: lengths {f.shape[0]} and {la.shape[0]}")
    d = la - f
    n = d.shape[0]
    md = float(np.mean(d))
    if method == "t":
        sd = float(np.std(d, ddof=1))
        if sd == 0.0:
            raise ValueError("paired differences have zero variance; the t-test is undefined")
        t = md / (sd / math.sqrt(n))
        df = n - 1
        if alternative == "two-sided":
            p = 2.0 * float(_st.t.sf(abs(t), df))
        elif alternative == "less":
            p = float(_st.t.cdf(t, df))
        elif alternative == "greater":
            p = float(_st.t.sf(t, df))
        else:
            raise ValueError(f"unknown alternative {alternative!r}")
        return PairedTestResult(t, min(1.0, p), n, md, "t", float(df))
    if method == "signed-rank":
        if np.all(d == 0):
            raise ValueError("all paired differences are zero; the signed-rank test is undefined")
        res = _st.wilcoxon(la, f, alternative=alternative)
        return PairedTestResult(float(res.statistic), float(res.pvalue), n, md, "signed-rank")
    raise ValueError(f"method must be t or signed-rank, got {method!r}")


# --------------------------------------------------------------------------- Hotelling


@dataclass(frozen=True)
class HotellingResult:
    """Hotelling's T² with its exact F transform: F ~ F(df1, df2) under H0."""

    statistic: float  # T²
    f: float
    df1: int
    df2: int
    pvalue: float
    mean_difference: tuple[float, ...]

    @property
    def t2(self) -> float:
        """Alias of ``statistic``."""
        return self.statistic


def _quad_form(s: FloatArray, d: FloatArray) -> float:
    if np.linalg.matrix_rank(s) < s.shape[0]:
        raise ValueError("covariance matrix is singular (too few or collinear observations)")
    return float(d @ np.linalg.solve(s, d))


def hotelling_t2_one_sample(x: npt.ArrayLike, mu0: npt.ArrayLike | None = None) -> HotellingResult:
    """One-sample Hotelling T² = n·(x̄ − μ0)ᵀ S⁻¹ (x̄ − μ0), F = (n − p)/(p(n − 1))·T².

    ``x`` is n × p (e.g. per-subject last − first of (θ̄, θ_SD, ω_SD)); μ0
    defaults to 0. Needs n > p and a non-singular covariance.
    """
    a = _mat("X", x)
    n, p = a.shape
    if n <= p:
        raise ValueError(f"one-sample T² needs more observations than variables: n={n}, p={p}")
    mu = np.zeros(p) if mu0 is None else np.asarray(mu0, dtype=np.float64).reshape(-1)
    if mu.shape[0] != p or not np.isfinite(mu).all():
        raise ValueError(f"mu0 must be {p} finite values")
    d = a.mean(axis=0) - mu
    s = np.atleast_2d(np.cov(a, rowvar=False, ddof=1))
    t2 = n * _quad_form(s, d)
    f = (n - p) / (p * (n - 1)) * t2
    pv = float(_st.f.sf(f, p, n - p))
    return HotellingResult(t2, f, p, n - p, pv, tuple(float(v) for v in d))


def hotelling_t2_paired(first: npt.ArrayLike, last: npt.ArrayLike) -> HotellingResult:
    """First-vs-last within subjects: one-sample T² on last − first ([LI] §4.1.5 MANOVA1)."""
    f = _mat("first", first)
    la = _mat("last", last)
    if f.shape != la.shape:
        raise ValueError(f"first and last must have the same shape: {f.shape} vs {la.shape}")
    return hotelling_t2_one_sample(la - f)


def hotelling_t2_two_sample(x: npt.ArrayLike, y: npt.ArrayLike) -> HotellingResult:
    """Two-sample Hotelling T² with pooled covariance.

    T² = n1·n2/(n1 + n2)·(x̄ − ȳ)ᵀ S_p⁻¹ (x̄ − ȳ),
    F = (n1 + n2 − p − 1)/(p(n1 + n2 − 2))·T² ~ F(p, n1 + n2 − p − 1).
    """
    a = _mat("X", x)
    b = _mat("Y", y)
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"X and Y need the same variables: {a.shape[1]} vs {b.shape[1]}")
    n1, p = a.shape
    n2 = b.shape[0]
    df2 = n1 + n2 - p - 1
    if n1 < 2 or n2 < 2 or df2 < 1:
        raise ValueError(f"two-sample T² needs n1, n2 >= 2 and n1 + n2 > p + 1: {n1}, {n2}, p={p}")
    s1 = np.atleast_2d(np.cov(a, rowvar=False, ddof=1))
    s2 = np.atleast_2d(np.cov(b, rowvar=False, ddof=1))
    sp = ((n1 - 1) * s1 + (n2 - 1) * s2) / (n1 + n2 - 2)
    d = a.mean(axis=0) - b.mean(axis=0)
    t2 = n1 * n2 / (n1 + n2) * _quad_form(sp, d)
    f = df2 / (p * (n1 + n2 - 2)) * t2
    pv = float(_st.f.sf(f, p, df2))
    return HotellingResult(t2, f, p, df2, pv, tuple(float(v) for v in d))


# --------------------------------------------------------------------------- progress


@dataclass(frozen=True)
class FirstOrderFit:
    """Least-squares line X̂(s) = intercept + slope·s over sessions ([KIM] §V)."""

    slope: float
    intercept: float
    sessions: tuple[float, ...]

    def predict(self, session: float) -> float:
        """X̂ at ``session``."""
        return self.intercept + self.slope * session

    @property
    def fitted(self) -> tuple[float, ...]:
        """X̂ at every session."""
        return tuple(self.predict(s) for s in self.sessions)


def session_scalar(values: npt.ArrayLike) -> float:
    """One scalar per session: the mean over the session's tasks/repetitions ([KIM] §V)."""
    return float(np.mean(_vec("values", values)))


def first_order_fit(values: npt.ArrayLike, sessions: npt.ArrayLike | None = None) -> FirstOrderFit:
    """First-order polynomial fit of per-session scalars ([KIM] §V).

    ``sessions`` defaults to 1, 2, …, S. Needs at least two distinct sessions.
    """
    y = _vec("values", values, 2)
    s = (
        np.arange(1, y.shape[0] + 1, dtype=np.float64)
        if sessions is None
        else _vec("sessions", sessions, 2)
    )
    if s.shape != y.shape:
        raise ValueError(f"sessions and values differ in length: {s.shape[0]} vs {y.shape[0]}")
    sc = s - s.mean()
    sxx = float(sc @ sc)
    if sxx == 0.0:
        raise ValueError("first-order fit needs at least two distinct sessions")
    slope = float(sc @ (y - y.mean())) / sxx
    intercept = float(y.mean()) - slope * float(s.mean())
    return FirstOrderFit(slope, intercept, tuple(float(v) for v in s))


def relative_improvement(values: npt.ArrayLike, sessions: npt.ArrayLike | None = None) -> float:
    """I = (X̂(S) − X̂(1))/X̂(1) × 100 on the first-order fit ([KIM] Eq. 15).

    X̂(1) and X̂(S) are the fit at the first and last session. A fit that is 0
    at the first session raises ValueError (I undefined).
    """
    fit = first_order_fit(values, sessions)
    x1 = fit.predict(min(fit.sessions))
    xs = fit.predict(max(fit.sessions))
    if x1 == 0.0:
        raise ValueError("relative improvement undefined: the fit is 0 at the first session")
    return (xs - x1) / x1 * 100.0


# --------------------------------------------------------------------------- phase change


MetricRow = TaskMetrics | Mapping[str, float | int | None]


def _as_mapping(m: MetricRow) -> Mapping[str, float | int | None]:
    return m.to_dict() if isinstance(m, TaskMetrics) else m


def phase_change(
    first: TaskMetrics | Mapping[str, float | int | None],
    last: TaskMetrics | Mapping[str, float | int | None],
    keys: Iterable[str] = PHASE_CHANGE_KEYS,
) -> dict[str, float]:
    """Training effect of a phase: last − first per metric ([LI] Table VI).

    Negative means the error went down. [LI] Table VI prints "Change" as
    first − last (a reduction), i.e. the negative of this.
    """
    f = _as_mapping(first)
    la = _as_mapping(last)
    out: dict[str, float] = {}
    for k in keys:
        if k not in f or k not in la:
            raise ValueError(f"metric {k!r} missing from first or last")
        fv, lv = f[k], la[k]
        if fv is None or lv is None or not (math.isfinite(fv) and math.isfinite(lv)):
            raise ValueError(f"metric {k!r} must be finite in both first and last")
        out[k] = float(lv) - float(fv)
    return out


@dataclass(frozen=True)
class PhaseChangeSummary:
    """Across-subject means in the layout of [LI] Table VI (change = last − first)."""

    first_mean: dict[str, float]
    last_mean: dict[str, float]
    change_mean: dict[str, float]
    n: int


def phase_change_summary(
    firsts: Sequence[TaskMetrics | Mapping[str, float | int | None]],
    lasts: Sequence[TaskMetrics | Mapping[str, float | int | None]],
    keys: Iterable[str] = PHASE_CHANGE_KEYS,
) -> PhaseChangeSummary:
    """Mean first, mean last and mean (last − first) over subjects ([LI] Table VI)."""
    if len(firsts) != len(lasts) or not firsts:
        raise ValueError("firsts and lasts must be non-empty and pair up")
    ks = tuple(keys)
    changes = [phase_change(f, la, ks) for f, la in zip(firsts, lasts, strict=True)]

    def mean_of(rows: Sequence[TaskMetrics | Mapping[str, float | int | None]], k: str) -> float:
        vals = [_as_mapping(r)[k] for r in rows]
        return float(np.mean([float(v) for v in vals if v is not None]))

    return PhaseChangeSummary(
        first_mean={k: mean_of(firsts, k) for k in ks},
        last_mean={k: mean_of(lasts, k) for k in ks},
        change_mean={k: float(np.mean([c[k] for c in changes])) for k in ks},
        n=len(firsts),
    )
