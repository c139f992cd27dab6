"""Stability margins and the frequency limit ([LI] §3.3.3, [LI13] §III; SPEC §1.2 6, 7).

Stability margins. As in [LI] §3.3.3 the subsystem is the slave side with the
master velocity as an exogenous input and the output torque as a constant
load (so it drops out of the linearisation); viscous friction is constant and
Coulomb friction is dropped. The continuous plant — loop inductance and
resistance, the slave's back-EMF (a physical feedback, kept inside the plant),
torque constant, inertia, viscous friction — is discretised exactly under the
1 kHz zero-order hold, and the loop is broken at the duty α::

    L(z) = U_s · [C_ω(z)·P_ω(z) + C_θ(z)·P_θ(z)]
    C_x(z) = Kp_x·(1 + Ki_x·T·z/(z − 1) + Kd_x·D(z))

with P_ω, P_θ the ZOH transfer functions from e_sup to the slave's rate and
angle, D(z) the controller's (optionally low-passed) backward difference and
T·z/(z − 1) its integrator. Unit convention that makes the published gains
meaningful: errors in rad and rad/s at the terminal (handle side), α a
dimensionless duty, e_sup = α·U_s with U_s = 12 V. Read in degrees (×57.3) or
motor-side (×N) units the same numbers give an unstable loop — both are
reported for contrast.

Frequency limit. A stepped sine on the bench: the driving motor's speed loop
imposes a sinusoidal master velocity of fixed amplitude, the slave is free
(no load, as in [LI] §3.3.4D), and at each frequency the complex ratio of
slave to master velocity is fitted. The limit is the lowest frequency at which
the slave no longer mirrors the master, which we define (our choice) as the
mirror error |1 − ω2/ω1| reaching 1/√2 (−3 dB of the master's motion).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.linalg import expm

from gateway.control.controller import ControllerGains
from gateway.control.estimator import lowpass_coefficient
from gateway.experiments.bench import Bench, bench_params, run_bench
from gateway.rig.sim.params import RigParams

__all__ = ["frequency_limit", "loop_margins", "mirror_response", "stability_margins"]

DT = 1e-3


def _plant(params: RigParams, eta: float, freqs_hz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """ZOH-discretised slave plant: (P_ω(z), P_θ(z)) on the unit circle at ``freqs_hz``."""
    k, n = params.torque_constant_nm_per_a, params.gear_ratio_2
    r, l_ = params.loop_resistance_ohm, params.loop_inductance_h
    j, b = params.terminal_inertia_kg_m2(2), params.terminal_viscous_nm_s_rad(2)
    a = np.array(
        [
            [-r / l_, -k * n / l_, 0.0],
            [eta * n * k / j, -b / j, 0.0],
            [0.0, 1.0, 0.0],
        ]
    )
    bvec = np.array([[1.0 / l_], [0.0], [0.0]])
    aug = np.zeros((4, 4))
    aug[:3, :3] = a
    aug[:3, 3:] = bvec
    e = expm(aug * DT)
    ad, bd = e[:3, :3], e[:3, 3]
    if freqs_hz.size == 0:
        return np.empty(0, dtype=complex), np.empty(0, dtype=complex)
    z = np.exp(1j * 2 * np.pi * freqs_hz * DT)
    p_w = np.empty(len(z), dtype=complex)
    p_t = np.empty(len(z), dtype=complex)
    eye = np.eye(3)
    for m, zm in enumerate(z):
        x = np.linalg.solve(zm * eye - ad, bd)
        p_w[m], p_t[m] = x[1], x[2]
    return p_w, p_t


def _plant_polys(params: RigParams, eta: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(num_ω, num_θ, den) polynomials in z of the ZOH plant (for the closed-loop poles)."""
    k, n = params.torque_constant_nm_per_a, params.gear_ratio_2
    r, l_ = params.loop_resistance_ohm, params.loop_inductance_h
    j, b = params.terminal_inertia_kg_m2(2), params.terminal_viscous_nm_s_rad(2)
    a = np.array([[-r / l_, -k * n / l_, 0.0], [eta * n * k / j, -b / j, 0.0], [0.0, 1.0, 0.0]])
    aug = np.zeros((4, 4))
    aug[:3, :3] = a
    aug[0, 3] = 1.0 / l_
    e = expm(aug * DT)
    ad, bd = e[:3, :3], e[:3, 3]
    den = np.poly(ad)
    # C·adj(zI − A)·B = det(zI − A + B·C) − det(zI − A)
    num_w = np.poly(ad - np.outer(bd, [0.0, 1.0, 0.0])) - den
    num_t = np.poly(ad - np.outer(bd, [0.0, 0.0, 1.0])) - den
    return num_w, num_t, den


def _closed_loop_radius(
    params: RigParams,
    gains: ControllerGains,
    *,
    eta: float,
    error_scale: float,
    estimator_cutoff_hz: float,
    derivative_cutoff_hz: float,
    delay_ticks: int,
) -> float:
    """Largest closed-loop pole modulus (< 1 ⇔ stable), from 1 + L(z) = 0 as polynomials."""
    pm, pa = np.polymul, np.polyadd
    num_w, num_t, den = _plant_polys(params, eta)
    g = gains
    # I(z) = T·z/(z − 1); D(z) = a·(z − 1)/T / (z − (1 − a)); F(z) = a·z/(z − (1 − a))
    a_d = lowpass_coefficient(derivative_cutoff_hz, DT)
    i_n, i_d = np.array([DT, 0.0]), np.array([1.0, -1.0])
    d_n, d_d = np.array([a_d / DT, -a_d / DT]), np.array([1.0, -(1.0 - a_d)])

    def pid(kp: float, ki: float, kd: float) -> tuple[np.ndarray, np.ndarray]:
        # kp·(1 + ki·I + kd·D) over the common denominator i_d·d_d
        dd = pm(i_d, d_d)
        nn = pa(pa(dd, ki * pm(i_n, d_d)), kd * pm(d_n, i_d))
        return kp * nn, dd

    cw_n, cw_d = pid(g.kp_omega, g.ki_omega, g.kd_omega)
    ct_n, ct_d = pid(g.kp_theta, g.ki_theta, g.kd_theta)
    if estimator_cutoff_hz > 0.0:
        a_v = lowpass_coefficient(estimator_cutoff_hz, DT)
        # ω̂ = (z − 1)/(T·z) · a·z/(z − (1 − a)) · θ
        mw_n = pm(num_t, np.array([a_v / DT, -a_v / DT]))
        mw_d = pm(den, np.array([1.0, -(1.0 - a_v)]))
    else:
        mw_n, mw_d = num_w, den
    # L = k·[cw·mw + ct·pt], pt = num_t/den; common denominator
    d_all = pm(pm(cw_d, mw_d), pm(ct_d, den))
    n_all = pa(pm(pm(cw_n, mw_n), pm(ct_d, den)), pm(pm(ct_n, num_t), pm(cw_d, mw_d)))
    n_all = params.supply_voltage_v * error_scale * n_all
    d_all = pm(d_all, np.r_[1.0, np.zeros(delay_ticks)])  # z^delay in the denominator
    char = pa(d_all, n_all)
    return float(np.max(np.abs(np.roots(char))))


def _margins(loop: np.ndarray, freqs_hz: np.ndarray) -> dict[str, float]:
    mag = np.abs(loop)
    phase = np.degrees(np.unwrap(np.angle(loop)))
    out = {
        "gain_margin_db": math.inf,
        "phase_crossover_hz": math.nan,
        "phase_margin_deg": math.inf,
        "gain_crossover_hz": math.nan,
    }
    # gain crossovers: |L| passes through 1
    for m in np.nonzero(np.diff(np.sign(mag - 1.0)))[0]:
        f = float(np.interp(0.0, [mag[m] - 1, mag[m + 1] - 1], freqs_hz[m : m + 2]))
        ph = float(np.interp(f, freqs_hz[m : m + 2], phase[m : m + 2]))
        pm = ((ph + 180.0) + 180.0) % 360.0 - 180.0
        if abs(pm) < abs(out["phase_margin_deg"]):
            out["phase_margin_deg"], out["gain_crossover_hz"] = pm, f
    # phase crossovers: phase passes through −180° (mod 360°)
    wrapped = (phase + 180.0) % 360.0 - 180.0  # 0 at −180°
    for m in np.nonzero(np.diff(np.sign(wrapped)))[0]:
        if abs(wrapped[m] - wrapped[m + 1]) > 180.0:
            continue  # a wrap of the phase, not a crossing
        f = float(np.interp(0.0, [wrapped[m], wrapped[m + 1]], freqs_hz[m : m + 2]))
        g = float(np.interp(f, freqs_hz[m : m + 2], mag[m : m + 2]))
        gm = -20.0 * math.log10(g)
        if abs(gm) < abs(out["gain_margin_db"]):
            out["gain_margin_db"], out["phase_crossover_hz"] = gm, f
    return out


def loop_margins(
    params: RigParams | None = None,
    gains: ControllerGains | None = None,
    *,
    eta: float = 1.0,
    error_scale: float = 1.0,
    estimator_cutoff_hz: float = 0.0,
    derivative_cutoff_hz: float = 0.0,
    delay_ticks: int = 0,
) -> dict[str, float]:
    """Margins of the linearised discrete loop.

    ``error_scale`` multiplies every gain (180/π: gains read as per-degree;
    N: motor-side units). ``estimator_cutoff_hz`` > 0 measures ω by the
    count-difference estimator with that low-pass (as built) instead of ideally.
    ``delay_ticks`` adds a transport delay (a rig whose command lands a tick
    late). The closed-loop pole radius is computed independently of the margins
    (a loop with |L| > 1 up to Nyquist has no crossover to measure).
    """
    params = params if params is not None else bench_params(66, 66)
    g = gains if gains is not None else ControllerGains()
    freqs = np.logspace(-2, math.log10(0.4999 / DT), 6000)
    z = np.exp(1j * 2 * np.pi * freqs * DT)
    p_w, p_t = _plant(params, eta, freqs)
    integ = DT * z / (z - 1.0)
    a_d = lowpass_coefficient(derivative_cutoff_hz, DT)
    diff = (1.0 - 1.0 / z) / DT * a_d / (1.0 - (1.0 - a_d) / z)
    c_w = g.kp_omega * (1.0 + g.ki_omega * integ + g.kd_omega * diff)
    c_t = g.kp_theta * (1.0 + g.ki_theta * integ + g.kd_theta * diff)
    if estimator_cutoff_hz > 0.0:
        a_v = lowpass_coefficient(estimator_cutoff_hz, DT)
        measured_w = p_t * (1.0 - 1.0 / z) / DT * a_v / (1.0 - (1.0 - a_v) / z)
    else:
        measured_w = p_w
    loop = params.supply_voltage_v * error_scale * (c_w * measured_w + c_t * p_t)
    loop = loop * z ** (-delay_ticks)
    out = _margins(loop, freqs)
    out["closed_loop_pole_radius"] = _closed_loop_radius(
        params,
        g,
        eta=eta,
        error_scale=error_scale,
        estimator_cutoff_hz=estimator_cutoff_hz,
        derivative_cutoff_hz=derivative_cutoff_hz,
        delay_ticks=delay_ticks,
    )
    out["closed_loop_stable"] = out["closed_loop_pole_radius"] < 1.0
    return out


def stability_margins() -> dict[str, Any]:
    """SPEC §1.2 item 6: gain and phase margins with the published gains ([LI] §3.3.3)."""
    params = bench_params(66, 66)
    paper = loop_margins(params)
    built = loop_margins(
        params,
        eta=params.gear_efficiency_2,
        estimator_cutoff_hz=100.0,
        derivative_cutoff_hz=100.0,
    )
    per_degree = loop_margins(params, error_scale=180.0 / math.pi)
    motor_side = loop_margins(params, error_scale=params.gear_ratio_2)
    return {
        "gain_margin_db": paper["gain_margin_db"],
        "phase_margin_deg": paper["phase_margin_deg"],
        "paper_gain_margin_db": 13.0,
        "paper_phase_margin_deg": 54.3,
        "units": (
            "gains act on errors in rad and rad/s at the terminal (handle side); alpha is a "
            "dimensionless duty, e_sup = alpha*U_s with U_s = 12 V; plant: [LI] appendix model "
            "(eta = 1, viscous friction only), 66:66 bench without forearms, 1 kHz ZOH"
        ),
        "gain_crossover_hz": paper["gain_crossover_hz"],
        "paper_gain_crossover_hz": 5.35,
        "phase_crossover_hz": paper["phase_crossover_hz"],
        "paper_phase_crossover_hz": 214.0,
        "as_built": built,  # η = 0.7, ω from the count estimator (100 Hz), Kd low-pass 100 Hz
        "gains_per_degree": per_degree,
        "gains_motor_side": motor_side,
    }


def mirror_response(
    params: RigParams, freq_hz: float, amplitude_rad_s: float, periods: float = 6.0
) -> complex:
    """Complex ratio ω2/ω1 at ``freq_hz`` on the bench (driving motor on 1, slave free)."""
    settle = max(0.3, 2.0 / freq_hz)
    duration = settle + periods / freq_hz
    w = 2 * math.pi * freq_hz

    def omega_ref(t: float) -> float:
        return amplitude_rad_s * math.sin(w * t)

    # a stiffer speed loop than the default so the master follows up to ~50 Hz
    rec = run_bench(params, Bench(omega_ref=omega_ref, kp_nm_s_rad=40.0), duration)
    sel = rec.t_s >= settle
    t = rec.t_s[sel]
    basis = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])

    def phasor(y: np.ndarray) -> complex:
        c = np.linalg.lstsq(basis, y, rcond=None)[0]
        return complex(c[0], c[1])

    return phasor(rec.omega_2[sel]) / phasor(rec.omega_1[sel])


def frequency_limit(
    amplitude_dps: float = 30.0,
    freqs_hz: tuple[float, ...] = (2, 5, 10, 15, 20, 25, 30, 40, 50, 70, 100),
) -> dict[str, Any]:
    """SPEC §1.2 item 7: the frequency above which the slave no longer mirrors the master."""
    params = bench_params(66, 66)
    threshold = 1.0 / math.sqrt(2.0)
    amp = math.radians(amplitude_dps)
    rows = []
    limit = math.nan
    prev: tuple[float, float] | None = None
    for f in freqs_hz:
        ratio = mirror_response(params, f, amp)
        err = abs(1.0 - ratio)
        rows.append(
            {
                "freq_hz": f,
                "gain": abs(ratio),
                "phase_deg": math.degrees(math.atan2(ratio.imag, ratio.real)),
                "mirror_error": err,
            }
        )
        if math.isnan(limit) and err >= threshold:
            if prev is None:
                limit = f
            else:
                # log-frequency interpolation between the bracketing steps
                f0, e0 = prev
                x = (threshold - e0) / (err - e0)
                limit = math.exp(math.log(f0) + x * (math.log(f) - math.log(f0)))
        prev = (f, err)
    return {
        "limit_hz": limit,
        "paper_limit_hz": 30,
        "criterion": "lowest frequency with |1 - omega2/omega1| >= 1/sqrt(2), slave unloaded",
        "amplitude_dps": amplitude_dps,
        "accel_at_limit_dps2": amplitude_dps * 2 * math.pi * limit,
        "sweep": rows,
    }
