"""Dynamic trapezoid reference trajectories (SPEC §5, [LI] §4.1.4, Fig. 4-1/4-10).

A task's reference θ_ref(t) rises at constant speed v from the base angle to
the period's peak A_j, dwells, falls at v back to the base, dwells, and repeats
for the next peak. The band is θ_Uref = θ_ref + d/2, θ_Lref = θ_ref − d/2
(vertical width d; perpendicular width d·cos α with α = arctan(ω_ref), ω_ref in
rad/s, [LI] §4.1.4).

Construction is exact and piecewise: the knot times are computed once from
the parameters and every sample is evaluated in closed form at t_i = i / rate
from its own segment's start angle, so nothing is integrated or accumulated
and a long task does not drift.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from .schemas import TaskParameters, min_duration_s

__all__ = ["Reference", "generate_reference", "generate_task_set", "reference_knots"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Reference:
    """A sampled task reference, SI units (rad, rad/s, s).

    Arrays are read-only float64 of equal length; ``len(ref)`` is the number
    of samples. ``alpha_rad`` = arctan(ω_ref in rad/s) ([LI] §4.1.4).
    """

    t_s: FloatArray
    theta_ref_rad: FloatArray
    omega_ref_rad_s: FloatArray
    theta_upper_rad: FloatArray
    theta_lower_rad: FloatArray
    alpha_rad: FloatArray
    band_width_rad: float
    rate_hz: float = 1000.0
    dwell_s: float = 0.0
    knots_s: tuple[float, ...] = field(default=())

    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    def to_degrees(self) -> dict[str, FloatArray]:
        """Columns at the public edge: degrees and degrees per second."""
        return {
            "t_s": self.t_s,
            "theta_ref_deg": np.rad2deg(self.theta_ref_rad),
            "omega_ref_dps": np.rad2deg(self.omega_ref_rad_s),
            "theta_upper_deg": np.rad2deg(self.theta_upper_rad),
            "theta_lower_deg": np.rad2deg(self.theta_lower_rad),
            "alpha_deg": np.rad2deg(self.alpha_rad),
        }


def reference_knots(params: TaskParameters) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Segment start times (s), start angles (rad) and velocities (rad/s).

    Segments: lead-in at base, then per period rise, dwell at peak, fall, dwell
    at base (SPEC §5). The last segment ends at ``duration_s``.
    """
    v = np.deg2rad(params.speed_dps)
    base = np.deg2rad(params.base_angle_deg)
    dwell = params.dwell_s
    lengths: list[float] = [params.lead_in_s]
    starts: list[float] = [base]
    vels: list[float] = [0.0]
    for peak_deg in params.peaks_deg:
        peak = float(np.deg2rad(peak_deg))
        ramp = abs(peak_deg - params.base_angle_deg) / params.speed_dps
        sign = 1.0 if peak > base else -1.0
        lengths += [ramp, dwell, ramp, dwell]
        starts += [base, peak, peak, base]
        vels += [sign * v, 0.0, -sign * v, 0.0]
    t_start = np.concatenate(([0.0], np.cumsum(lengths[:-1])))
    return t_start, np.asarray(starts, dtype=np.float64), np.asarray(vels, dtype=np.float64)


def _readonly(a: FloatArray) -> FloatArray:
    a.setflags(write=False)
    return a


def generate_reference(params: TaskParameters, rate_hz: float = 1000.0) -> Reference:
    """Sample the trapezoid reference of SPEC §5 at ``rate_hz``.

    Returns t = i/rate for i in [0, round(duration·rate)), θ_ref, ω_ref, the band
    θ_Uref/θ_Lref = θ_ref ± d/2 and α = arctan(ω_ref) ([LI] §4.1.4), all SI.
    With ``corner_blend_s`` = τ > 0 each corner is replaced by a parabola of
    length τ centred on it (velocity changes linearly), keeping the ramps and
    dwells exact outside the blend windows.

    Raises ValueError for a non-positive or non-finite rate or a task shorter
    than one sample.
    """
    if not np.isfinite(rate_hz) or rate_hz <= 0:
        raise ValueError(f"rate_hz must be a positive finite number, got {rate_hz!r}")
    n = round(params.duration_s * rate_hz)
    if n < 2:
        raise ValueError(f"duration_s={params.duration_s:g} gives fewer than 2 samples")
    t = np.arange(n, dtype=np.float64) / rate_hz
    t_start, theta_start, vel = reference_knots(params)
    # Sample i belongs to segment k when t_start[k] <= t_i < t_start[k+1].
    bounds = np.searchsorted(t, t_start, side="left")
    counts = np.diff(np.append(bounds, n))
    omega = np.repeat(vel, counts)
    theta = t - np.repeat(t_start, counts)
    theta *= omega
    theta += np.repeat(theta_start, counts)
    tau = params.corner_blend_s
    alpha = np.repeat(np.arctan(vel), counts)
    if tau > 0:
        _blend_corners(t, theta, omega, alpha, t_start[1:], np.diff(vel), tau)
    half = 0.5 * float(np.deg2rad(params.band_width_deg))
    return Reference(
        t_s=_readonly(t),
        theta_ref_rad=_readonly(theta),
        omega_ref_rad_s=_readonly(omega),
        theta_upper_rad=_readonly(theta + half),
        theta_lower_rad=_readonly(theta - half),
        alpha_rad=_readonly(alpha),
        band_width_rad=2.0 * half,
        rate_hz=float(rate_hz),
        dwell_s=params.dwell_s,
        knots_s=(*(float(x) for x in t_start), float(params.duration_s)),
    )


def _blend_corners(
    t: FloatArray,
    theta: FloatArray,
    omega: FloatArray,
    alpha: FloatArray,
    corners: FloatArray,
    dv: FloatArray,
    tau: float,
) -> None:
    """Add the parabolic blend correction around every corner, in place.

    Inside (c − τ/2, c + τ/2) the blended curve is θ_c + v_in·(t − c) +
    Δv·s²/(2τ), s = t − c + τ/2; the linear curve is θ_c + v_in·(t − c) +
    Δv·max(0, t − c). Windows do not overlap (validated in TaskParameters), so
    each corner touches only its own slice of samples.
    """
    half = 0.5 * tau
    for c, d in zip(corners.tolist(), dv.tolist(), strict=True):
        if d == 0.0:
            continue
        i0 = int(np.searchsorted(t, c - half, side="right"))
        i1 = int(np.searchsorted(t, c + half, side="left"))
        if i1 <= i0:
            continue
        tt = t[i0:i1]
        sl = tt - (c - half)
        theta[i0:i1] += d * (sl * sl / (2.0 * tau) - np.maximum(tt - c, 0.0))
        omega[i0:i1] += d * (sl / tau - (tt >= c))
        alpha[i0:i1] = np.arctan(omega[i0:i1])


def generate_task_set(
    base: TaskParameters,
    n_tasks: int,
    seed: int,
    rom_min_deg: float,
    rom_max_deg: float,
) -> list[TaskParameters]:
    """Task set for a phase (SPEC §5, [LI] §4.1.4, §4.2.2).

    The first and last task are ``base`` (one fixed reference, so first vs
    last compares like with like). The tasks between keep speed, band, base,
    duration and the number of periods, but draw new peaks and their order
    from ``seed`` (numpy PCG64): each peak amplitude is uniform in
    [0.8·min, 1.2·max] of the base task's amplitudes, clipped into the range
    of motion, rounded to 0.5°, and scaled down if needed so the periods
    still fit the duration with the minimum dwell. The peaks go to the side of
    the base angle where the base task's peaks lie (on average). Every peak
    lies inside [rom_min_deg, rom_max_deg]; a base task outside it raises
    ValueError.
    """
    if n_tasks < 1:
        raise ValueError(f"n_tasks must be at least 1, got {n_tasks}")
    base.check_rom(rom_min_deg, rom_max_deg)
    if n_tasks == 1:
        return [base]
    rng = np.random.default_rng(seed)
    b = base.base_angle_deg
    amps = np.abs(np.asarray(base.peaks_deg) - b)
    direction = 1.0 if float(np.mean(np.asarray(base.peaks_deg) - b)) > 0 else -1.0
    room = (rom_max_deg - b) if direction > 0 else (b - rom_min_deg)
    lo = max(0.8 * float(amps.min()), 0.5)
    hi = min(1.2 * float(amps.max()), room)
    lo = min(lo, hi)
    # Ramps may use whatever the lead-in and the minimum dwells leave free.
    budget = base.duration_s - min_duration_s(base.speed_dps, [], b, base.lead_in_s, 0.0)
    budget -= 2.0 * len(base.peaks_deg) * base.min_dwell_s
    max_sum_amp = budget * base.speed_dps / 2.0
    tasks: list[TaskParameters] = [base]
    for _ in range(n_tasks - 2):
        new = _draw_amplitudes(rng, len(base.peaks_deg), lo, hi, max_sum_amp, base.peaks_deg, b)
        peaks = [b + direction * a for a in new]
        tasks.append(base.model_copy(update={"peaks_deg": peaks}))
    tasks.append(base)
    # Re-validate (model_copy does not run validators).
    return [TaskParameters.model_validate(t.model_dump()) for t in tasks]


def _draw_amplitudes(
    rng: np.random.Generator,
    n: int,
    lo: float,
    hi: float,
    max_sum: float,
    base_peaks: list[float],
    base_angle: float,
) -> list[float]:
    """Draw n amplitudes in [lo, hi], rounded to 0.5°, summing to at most max_sum."""
    for _ in range(32):
        a = np.round(rng.uniform(lo, hi, size=n) * 2.0) / 2.0
        a = np.clip(a, lo, hi)
        total = float(a.sum())
        if total > max_sum:
            a = np.floor(a * (max_sum / total) * 2.0) / 2.0
        a = np.maximum(a, 0.5)
        if float(a.sum()) > max_sum + 1e-9:
            continue
        if n == 1 or not np.allclose(a, np.abs(np.asarray(base_peaks) - base_angle)):
            return [float(x) for x in a]
    return [float(abs(p - base_angle)) for p in rng.permutation(np.asarray(base_peaks))]
