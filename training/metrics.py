"""Per-task performance metrics (SPEC §7).

Every function takes SI arrays (rad, rad/s, N·m) and returns SI values;
:meth:`TaskMetrics.to_dict` converts to the degree-unit keys of the public edge.
Means are over the task's N samples, as in the papers (uniform 1 kHz
sampling is assumed; the time vector is validated, not used as weights).

Bad input (NaN/inf, mismatched lengths, empty arrays, non-increasing time,
d ≤ 0) raises ValueError naming the problem; no metric is ever a silent NaN.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass

import numpy as np
import numpy.typing as npt

from . import catalogue

__all__ = [
    "DEFAULT_EI_THRESHOLD",
    "DEFAULT_EI_WIDTH",
    "TaskMetrics",
    "TorqueChannels",
    "band_error",
    "band_rms_error",
    "compute_task_metrics",
    "efficiency_index",
    "energy_recycling_efficiency",
    "force_sensing_coefficient",
    "max_tracking_gap",
    "mean_band_error",
    "position_mean_deviation",
    "range_of_motion",
    "rms",
    "score",
    "system_efficiency",
    "theta_rms",
    "travel_distance",
    "velocity_mean_deviation",
    "velocity_rms_error",
]

FloatArray = npt.NDArray[np.float64]
ArrayLike = npt.ArrayLike

#: Efficiency-index window ([KIM] Eq. 12) for one joint, our choice: the
#: sigmoid is centred at ω_s² = (2 °/s)² and its width h = threshold/5, so a
#: terminal at rest weighs < 0.7 % and one moving at the 8 °/s default ≈ 1.
DEFAULT_EI_THRESHOLD: float = float(np.deg2rad(2.0)) ** 2
DEFAULT_EI_WIDTH: float = DEFAULT_EI_THRESHOLD / 5.0


def _as_1d(name: str, x: ArrayLike) -> FloatArray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional, got shape {a.shape}")
    if a.shape[0] == 0:
        raise ValueError(f"{name} is empty")
    # A finite sum proves every sample finite (NaN/inf propagate); only an
    # overflowing sum needs the elementwise check.
    if not math.isfinite(float(np.sum(a))) and not np.isfinite(a).all():
        bad = int(np.count_nonzero(~np.isfinite(a)))
        raise ValueError(f"{name} contains {bad} NaN or infinite sample(s)")
    return a


def _dot(a: FloatArray, b: FloatArray) -> float:
    """Σ a·b without BLAS: OpenBLAS's threaded ddot spin-waits and, on a loaded
    2-core machine, made a 3 ms metrics call take 15–60 ms. einsum's own loop
    is single-threaded and predictable."""
    return float(np.einsum("i,i->", a, b))


def _same_length(**arrays: FloatArray) -> int:
    lengths = {k: v.shape[0] for k, v in arrays.items()}
    if len(set(lengths.values())) != 1:
        raise ValueError("mismatched lengths: " + ", ".join(f"{k}={n}" for k, n in lengths.items()))
    return int(next(iter(lengths.values())))


def _check_width(band_width_rad: float) -> float:
    d = float(band_width_rad)
    if not math.isfinite(d) or d <= 0:
        raise ValueError(f"band width must be positive and finite, got {band_width_rad!r}")
    return d


def rms(x: ArrayLike) -> float:
    """Root mean square sqrt(Σx²/N); rescaled when x² would overflow or underflow."""
    a = _as_1d("x", x)
    return _rms(a)


def _rms(a: FloatArray) -> float:
    with np.errstate(over="ignore"):
        ss = _dot(a, a)
    if math.isfinite(ss) and (ss == 0.0 or ss > 1e-200):
        return math.sqrt(ss / a.shape[0])
    scale = float(np.max(np.abs(a)))
    if scale == 0.0:
        return 0.0
    y = a / scale
    return scale * math.sqrt(_dot(y, y) / a.shape[0])


def theta_rms(theta_ref_rad: ArrayLike, theta_s_rad: ArrayLike) -> float:
    """θ_rms = sqrt(Σ(θ_ref − θ_s)²/N) ([LI] Eq. 22)."""
    ref = _as_1d("theta_ref", theta_ref_rad)
    s = _as_1d("theta_s", theta_s_rad)
    _same_length(theta_ref=ref, theta_s=s)
    return rms(ref - s)


def _score_from_rms(e_rms: float, d: float) -> float:
    raw = 100.0 - 40.0 * e_rms / (2.0 * d / 3.0)
    # Rounded to 1e-10 points (monotone, far below any display precision) so
    # that exact cases stay exact despite float summation: a constant 2d/3
    # offset scores 60.0, not 59.99999999999904.
    return round(min(100.0, max(0.0, raw)), 10)


def score(theta_ref_rad: ArrayLike, theta_s_rad: ArrayLike, band_width_rad: float) -> float:
    """Task score = 100 − 40·θ_rms/(2d/3), clamped to [0, 100] ([LI] Eq. 22, [LI13] Eq. 1).

    θ_rms = 2d/3 scores 60 (the pass mark), 0 scores 100, linear in between.
    The result is rounded to 1e-10 points so exact cases are exact.
    """
    d = _check_width(band_width_rad)
    return _score_from_rms(theta_rms(theta_ref_rad, theta_s_rad), d)


def band_error(
    theta_s_rad: ArrayLike, theta_upper_rad: ArrayLike, theta_lower_rad: ArrayLike
) -> FloatArray:
    """δθ per sample ([LI] Eq. 26): θ_s − θ_Uref above the band, θ_Lref − θ_s below, 0 inside.

    δθ ≥ 0 everywhere: it is the distance outside the band.
    """
    s = _as_1d("theta_s", theta_s_rad)
    up = _as_1d("theta_upper", theta_upper_rad)
    lo = _as_1d("theta_lower", theta_lower_rad)
    _same_length(theta_s=s, theta_upper=up, theta_lower=lo)
    if np.any(up < lo):
        raise ValueError("theta_upper is below theta_lower somewhere")
    return _band_error(s, up, lo)


def _band_error(s: FloatArray, up: FloatArray, lo: FloatArray) -> FloatArray:
    out: FloatArray = np.maximum(s - up, 0.0)
    out += np.maximum(lo - s, 0.0)
    return out


def mean_band_error(delta_theta_rad: ArrayLike) -> float:
    """θ̄ = Σδθ/N ([LI] Eq. 23)."""
    return float(np.mean(_as_1d("delta_theta", delta_theta_rad)))


def band_rms_error(delta_theta_rad: ArrayLike) -> float:
    """θ_SD = sqrt(Σδθ²/N) ([LI] Eq. 24; the paper calls it SD, it is an RMS)."""
    return rms(delta_theta_rad)


def velocity_rms_error(omega_ref_rad_s: ArrayLike, omega_s_rad_s: ArrayLike) -> float:
    """ω_SD = sqrt(Σ(ω_ref − ω_s)²/N) ([LI] Eq. 25)."""
    ref = _as_1d("omega_ref", omega_ref_rad_s)
    s = _as_1d("omega_s", omega_s_rad_s)
    _same_length(omega_ref=ref, omega_s=s)
    return rms(ref - s)


def position_mean_deviation(
    theta_ref_rad: ArrayLike, theta_s_rad: ArrayLike, omega_ref_rad_s: ArrayLike
) -> float:
    """θ_MD = Σ|(θ_ref − θ_s)·cos α|/N, α = arctan(ω_ref in rad/s) ([LI] Eq. 27)."""
    ref = _as_1d("theta_ref", theta_ref_rad)
    s = _as_1d("theta_s", theta_s_rad)
    w = _as_1d("omega_ref", omega_ref_rad_s)
    _same_length(theta_ref=ref, theta_s=s, omega_ref=w)
    # cos(arctan(w)) = 1/sqrt(1 + w²)
    return float(np.mean(np.abs(ref - s) / np.sqrt(1.0 + w * w)))


def velocity_mean_deviation(omega_ref_rad_s: ArrayLike, omega_s_rad_s: ArrayLike) -> float:
    """ω_MD = Σ|ω_ref − ω_s|/N ([LI] Eq. 28)."""
    ref = _as_1d("omega_ref", omega_ref_rad_s)
    s = _as_1d("omega_s", omega_s_rad_s)
    _same_length(omega_ref=ref, omega_s=s)
    return float(np.mean(np.abs(ref - s)))


def _max_abs_diff(a: FloatArray, b: FloatArray) -> float:
    diff = np.subtract(a, b)
    return float(max(np.max(diff), -np.min(diff)))


def max_tracking_gap(x1: ArrayLike, x2: ArrayLike) -> float:
    """Master–slave tracking error max|x1 − x2| (positions or velocities, [LI] §3.3.4)."""
    a = _as_1d("x1", x1)
    b = _as_1d("x2", x2)
    _same_length(x1=a, x2=b)
    return _max_abs_diff(a, b)


def range_of_motion(theta_rad: ArrayLike) -> float:
    """ROM = max θ − min θ ([KIM] Eq. 5, one joint)."""
    a = _as_1d("theta", theta_rad)
    return float(np.max(a) - np.min(a))


def travel_distance(theta_rad: ArrayLike) -> float:
    """Travel distance Σ|θ(n) − θ(n−1)| ([KIM] Eq. 6, one joint, angular)."""
    a = _as_1d("theta", theta_rad)
    return float(np.sum(np.abs(np.diff(a))))


def efficiency_index(
    theta_master_rad: ArrayLike,
    theta_slave_rad: ArrayLike,
    theta_ref_rad: ArrayLike,
    omega_slave_rad_s: ArrayLike,
    threshold: float = DEFAULT_EI_THRESHOLD,
    width: float = DEFAULT_EI_WIDTH,
) -> float:
    """Efficiency index, 1-DOF form of [KIM] Eq. 10–12, angles in rad.

    IEI(n) = W(n)·exp(−(θ_m − θ_s)²) / (1 + ((θ_s − θ_ref)/Δθ_s)²), EI = mean IEI,
    with Δθ_s = max θ_s − min θ_s (the slave's range, [KIM] after Eq. 11) and
    the window W = 1/(1 + exp(−(ω_s² − threshold)/width)) ([KIM] Eq. 12; the
    paper's θ_th = 1, h = 0.5 are for a 7-joint sum, ours are in
    docs/metrics.md). θ_ref plays the role of the desired joint angle. A trace
    with zero range (Δθ_s = 0) takes the denominator as 1 — see docs/metrics.md.
    """
    m = _as_1d("theta_master", theta_master_rad)
    s = _as_1d("theta_slave", theta_slave_rad)
    ref = _as_1d("theta_ref", theta_ref_rad)
    w = _as_1d("omega_slave", omega_slave_rad_s)
    _same_length(theta_master=m, theta_slave=s, theta_ref=ref, omega_slave=w)
    if not (math.isfinite(threshold) and math.isfinite(width)) or width <= 0:
        raise ValueError(
            f"efficiency-index window needs finite threshold and width > 0, "
            f"got {threshold!r}, {width!r}"
        )
    return _efficiency_index(m, s, ref, w, threshold, width)


def _efficiency_index(
    m: FloatArray, s: FloatArray, ref: FloatArray, w: FloatArray, threshold: float, width: float
) -> float:
    # W = 1/(1 + exp((threshold − ω²)/width)); exp may overflow to inf for a
    # terminal at rest with a narrow window, which correctly gives W = 0.
    with np.errstate(over="ignore"):
        iei = np.square(w)
        np.subtract(threshold, iei, out=iei)
        iei /= width
        np.exp(iei, out=iei)
    iei += 1.0
    np.reciprocal(iei, out=iei)
    gap = np.subtract(m, s)
    np.square(gap, out=gap)
    np.negative(gap, out=gap)
    np.exp(gap, out=gap)
    iei *= gap
    span = float(np.max(s) - np.min(s))
    if span > 0.0:
        z = np.subtract(s, ref, out=gap)
        z /= span
        np.square(z, out=z)
        z += 1.0
        iei /= z
    return float(np.mean(iei))


@dataclass(frozen=True)
class TorqueChannels:
    """Optional torque/electrical channels of a task ([LI] Eq. 13, 16, 20–21).

    ``torque_in_nm`` is the master (input) terminal torque and ``torque_out_nm``
    the slave (output) one, each in its terminal's own frame (sign conventions
    do not matter: λ_T is a magnitude and the mechanical powers are taken as
    magnitudes). ``current_a`` with ``e_sup_v`` (the bridge voltage) or
    ``duty`` (α ∈ [−1, 1], e_sup = α·U_s, SPEC §1.1) enables η_E and the
    supplementary power P_sup = e_sup·i ([LI] Eq. 21). ``emf_constant_v_s`` is
    the slave's back-EMF constant referred to the terminal (kE·N), used for
    P_M-s = e_s·i ([LI] Eq. 12).
    """

    torque_in_nm: FloatArray
    torque_out_nm: FloatArray
    current_a: FloatArray | None = None
    duty: FloatArray | None = None
    e_sup_v: FloatArray | None = None
    supply_v: float = 12.0
    emf_constant_v_s: float = 0.0199 * 66.0


def force_sensing_coefficient(torque_in_nm: ArrayLike, torque_out_nm: ArrayLike) -> float | None:
    """λ_T = ΔT_in/ΔT_out ([LI] Eq. 16), as the least-squares slope of T_in on T_out.

    The slope of the regression with intercept equals the slope of ΔT_in on
    ΔT_out for any reference torques T⁰, so the no-load torques need not be
    estimated (our choice; the paper averages the per-sample ratio). Returned
    as a magnitude; None when T_out does not vary (λ_T undefined).
    """
    tin = _as_1d("torque_in", torque_in_nm)
    tout = _as_1d("torque_out", torque_out_nm)
    _same_length(torque_in=tin, torque_out=tout)
    return _force_sensing(tin, tout)


def _force_sensing(tin: FloatArray, tout: FloatArray) -> float | None:
    n = int(tin.shape[0])
    x = tout - np.mean(tout)
    sxx = _dot(x, x)
    scale = float(max(np.max(tout), -np.min(tout)))
    if n < 2 or sxx <= (1e-12 * max(scale, 1e-300)) ** 2 * n:
        return None
    # Σx·(y − ȳ) = Σx·y because Σx = 0
    slope = _dot(x, tin) / sxx
    return abs(slope)


def energy_recycling_efficiency(
    omega_slave_rad_s: ArrayLike,
    current_a: ArrayLike,
    e_sup_v: ArrayLike,
    emf_constant_v_s: float = 0.0199 * 66.0,
) -> float | None:
    """η_E = (P_M-s − P_sup)/P_M-s × 100 % ([LI] Eq. 13), task-averaged powers.

    P_M-s = e_s·i = kE·N·ω_s·i ([LI] Eq. 12), P_sup = e_sup·i = α·U_s·i
    ([LI] Eq. 21, SPEC §1.1). The ratio does not depend on the current's sign
    convention. None when the slave motor's mean electromagnetic power is 0.
    """
    w = _as_1d("omega_slave", omega_slave_rad_s)
    i = _as_1d("current", current_a)
    e = _as_1d("e_sup", e_sup_v)
    _same_length(omega_slave=w, current=i, e_sup=e)
    return _energy_recycling(w, i, e, emf_constant_v_s)


def _energy_recycling(w: FloatArray, i: FloatArray, e: FloatArray, k: float) -> float | None:
    n = int(w.shape[0])
    p_m = k * _dot(w, i) / n
    p_sup = _dot(e, i) / n
    if p_m == 0.0:
        return None
    return (p_m - p_sup) / p_m * 100.0


def system_efficiency(
    torque_in_nm: ArrayLike,
    omega_in_rad_s: ArrayLike,
    torque_out_nm: ArrayLike,
    omega_out_rad_s: ArrayLike,
    p_sup_w: ArrayLike | None = None,
) -> float | None:
    """η_sys = P_out/(P_in + P_sup) × 100 % ([LI] Eq. 20–21), task-averaged powers.

    P_in = |mean(T_in·ω_in)|, P_out = |mean(T_out·ω_out)| (magnitudes, so the
    terminals' torque sign conventions do not matter), P_sup = mean(e_sup·i)
    (0 if not given). None when the denominator is not positive.
    """
    tin = _as_1d("torque_in", torque_in_nm)
    win = _as_1d("omega_in", omega_in_rad_s)
    tout = _as_1d("torque_out", torque_out_nm)
    wout = _as_1d("omega_out", omega_out_rad_s)
    _same_length(torque_in=tin, omega_in=win, torque_out=tout, omega_out=wout)
    p_sup = 0.0
    if p_sup_w is not None:
        ps = _as_1d("p_sup", p_sup_w)
        _same_length(torque_in=tin, p_sup=ps)
        p_sup = float(np.mean(ps))
    return _system_efficiency(tin, win, tout, wout, p_sup)


def _system_efficiency(
    tin: FloatArray, win: FloatArray, tout: FloatArray, wout: FloatArray, p_sup: float
) -> float | None:
    n = int(tin.shape[0])
    p_in = abs(_dot(tin, win)) / n
    p_out = abs(_dot(tout, wout)) / n
    denom = p_in + p_sup
    if not denom > 0.0:
        return None
    return p_out / denom * 100.0


_DEG = 180.0 / math.pi


@dataclass(frozen=True)
class TaskMetrics:
    """All per-task metrics of SPEC §7, SI inside (rad, rad/s).

    ``to_dict`` gives the public degree-unit keys used by the CLI, the backend
    and exports.
    """

    score: float
    theta_rms_rad: float
    theta_bar_rad: float
    theta_sd_rad: float
    omega_sd_rad_s: float
    theta_md_rad: float
    omega_md_rad_s: float
    max_gap_rad: float
    max_gap_rad_s: float
    rom_rad: float
    travel_rad: float
    efficiency_index: float
    n_samples: int
    duration_s: float
    measured_side: int
    band_width_rad: float
    force_sensing_coefficient: float | None = None
    eta_e_pct: float | None = None
    eta_sys_pct: float | None = None
    has_torques: bool = False

    def to_dict(self) -> dict[str, float | int | None]:
        """Degree-unit keys of the metric catalogue (``training.catalogue``), then the task's
        band width, sample count, duration and measured side; the torque metrics only when
        the task had torque channels."""
        out: dict[str, float | int | None] = {}
        for spec in catalogue.METRICS:
            if spec.needs_torques and not self.has_torques:
                continue
            value = getattr(self, spec.si_field)
            out[spec.key] = None if value is None else value * spec.edge_scale
        out |= {
            "band_width_deg": self.band_width_rad * _DEG,
            "n_samples": self.n_samples,
            "duration_s": self.duration_s,
            "measured_side": self.measured_side,
        }
        return out

    def as_si_dict(self) -> dict[str, object]:
        """All fields in SI, as stored."""
        return asdict(self)


def compute_task_metrics(
    t_s: ArrayLike,
    theta_ref_rad: ArrayLike,
    omega_ref_rad_s: ArrayLike,
    theta_1_rad: ArrayLike,
    theta_2_rad: ArrayLike,
    omega_1_rad_s: ArrayLike,
    omega_2_rad_s: ArrayLike,
    band_width_rad: float,
    measured_side: int = 2,
    torques: TorqueChannels | Mapping[str, ArrayLike] | None = None,
    ei_threshold: float = DEFAULT_EI_THRESHOLD,
    ei_width: float = DEFAULT_EI_WIDTH,
) -> TaskMetrics:
    """Compute every SPEC §7 per-task metric in one pass over the arrays.

    ``measured_side`` (1 or 2) picks θ_s, ω_s; the default 2 is the slave side
    by the default convention ([LI] §4.1.5 uses the slave/right terminal). The
    other side is the master for the efficiency index and η_sys. The band is
    θ_ref ± d/2 (SPEC §5). ``torques`` (a :class:`TorqueChannels` or a mapping
    with the same field names) adds λ_T, η_E and η_sys.
    """
    t = _as_1d("t_s", t_s)
    ref = _as_1d("theta_ref", theta_ref_rad)
    wref = _as_1d("omega_ref", omega_ref_rad_s)
    th1 = _as_1d("theta_1", theta_1_rad)
    th2 = _as_1d("theta_2", theta_2_rad)
    w1 = _as_1d("omega_1", omega_1_rad_s)
    w2 = _as_1d("omega_2", omega_2_rad_s)
    n = _same_length(
        t_s=t, theta_ref=ref, omega_ref=wref, theta_1=th1, theta_2=th2, omega_1=w1, omega_2=w2
    )
    if n < 2:
        raise ValueError("a task needs at least 2 samples")
    if not np.all(t[1:] > t[:-1]):
        raise ValueError("t_s must be strictly increasing")
    d = _check_width(band_width_rad)
    if measured_side == 2:
        ths, ws, thm, wm = th2, w2, th1, w1
    elif measured_side == 1:
        ths, ws, thm, wm = th1, w1, th2, w2
    else:
        raise ValueError(f"measured_side must be 1 or 2, got {measured_side!r}")

    with np.errstate(over="ignore", invalid="ignore"):
        err = ref - ths
        e_rms = _rms(err)
        # δθ = max(θ_s − θ_U, 0) + max(θ_L − θ_s, 0) with θ_U/L = θ_ref ± d/2 (Eq. 26)
        abs_err = np.abs(err)
        dtheta = abs_err - 0.5 * d
        np.maximum(dtheta, 0.0, out=dtheta)
        werr = np.subtract(wref, ws)
        # θ_MD: |err|·cos α with cos(arctan ω) = 1/sqrt(1 + ω²) (Eq. 27)
        sec_alpha = np.square(wref)
        sec_alpha += 1.0
        np.sqrt(sec_alpha, out=sec_alpha)
        abs_err /= sec_alpha
        theta_md = float(np.mean(abs_err))
        omega_sd = _rms(werr)
        np.abs(werr, out=werr)
        omega_md = float(np.mean(werr))
        metrics = TaskMetrics(
            score=_score_from_rms(e_rms, d),
            theta_rms_rad=e_rms,
            theta_bar_rad=float(np.mean(dtheta)),
            theta_sd_rad=_rms(dtheta),
            omega_sd_rad_s=omega_sd,
            theta_md_rad=theta_md,
            omega_md_rad_s=omega_md,
            max_gap_rad=_max_abs_diff(th1, th2),
            max_gap_rad_s=_max_abs_diff(w1, w2),
            rom_rad=float(np.max(ths) - np.min(ths)),
            travel_rad=float(np.sum(np.abs(np.diff(ths)))),
            efficiency_index=_efficiency_index(thm, ths, ref, ws, ei_threshold, ei_width),
            n_samples=n,
            duration_s=float(t[-1] - t[0]),
            measured_side=measured_side,
            band_width_rad=d,
        )
    _check_finite_result(metrics)

    if torques is None:
        return metrics
    tc = torques if isinstance(torques, TorqueChannels) else _torques_from_mapping(torques)
    tin = _as_1d("torque_in", tc.torque_in_nm)
    tout = _as_1d("torque_out", tc.torque_out_nm)
    _same_length(t_s=t, torque_in=tin, torque_out=tout)
    with np.errstate(over="ignore", invalid="ignore"):
        lam = _force_sensing(tin, tout)
        p_sup = 0.0
        eta_e: float | None = None
        if tc.current_a is not None and (tc.e_sup_v is not None or tc.duty is not None):
            cur = _as_1d("current", tc.current_a)
            if tc.e_sup_v is not None:
                e_sup = _as_1d("e_sup", tc.e_sup_v)
            else:
                assert tc.duty is not None
                e_sup = _as_1d("duty", tc.duty) * tc.supply_v
            _same_length(t_s=t, current=cur, e_sup=e_sup)
            eta_e = _energy_recycling(ws, cur, e_sup, tc.emf_constant_v_s)
            p_sup = _dot(e_sup, cur) / n
        eta_sys = _system_efficiency(tin, wm, tout, ws, p_sup)
    for name, value in (
        ("force_sensing_coefficient", lam),
        ("eta_e_pct", eta_e),
        ("eta_sys_pct", eta_sys),
    ):
        if value is not None and not math.isfinite(value):
            raise ValueError(f"{name} is not finite: input values too large (overflow)")
    return TaskMetrics(
        **{
            **asdict(metrics),
            "force_sensing_coefficient": lam,
            "eta_e_pct": eta_e,
            "eta_sys_pct": eta_sys,
            "has_torques": True,
        }
    )


def _check_finite_result(m: TaskMetrics) -> None:
    for name, value in asdict(m).items():
        if isinstance(value, float) and not math.isfinite(value):
            raise ValueError(f"{name} is not finite: input values too large (overflow)")


def _torques_from_mapping(m: Mapping[str, ArrayLike]) -> TorqueChannels:
    allowed = {
        "torque_in_nm",
        "torque_out_nm",
        "current_a",
        "duty",
        "e_sup_v",
        "supply_v",
        "emf_constant_v_s",
    }
    unknown = set(m) - allowed
    if unknown:
        raise ValueError(f"unknown torque channel(s): {', '.join(sorted(unknown))}")
    if "torque_in_nm" not in m or "torque_out_nm" not in m:
        raise ValueError("torques need torque_in_nm and torque_out_nm")

    def arr(key: str) -> FloatArray | None:
        return _as_1d(key, m[key]) if key in m else None

    tin = arr("torque_in_nm")
    tout = arr("torque_out_nm")
    assert tin is not None and tout is not None
    return TorqueChannels(
        torque_in_nm=tin,
        torque_out_nm=tout,
        current_a=arr("current_a"),
        duty=arr("duty"),
        e_sup_v=arr("e_sup_v"),
        supply_v=float(np.asarray(m.get("supply_v", 12.0))),
        emf_constant_v_s=float(np.asarray(m.get("emf_constant_v_s", 0.0199 * 66.0))),
    )
