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
slave to master velocity (the simulator's true rates) is fitted. The limit is
the lowest frequency at which the slave no longer mirrors the master, which we
define (our choice) as the mirror error |1 − ω2/ω1| reaching 1/√2 (−3 dB of
the master's motion).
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
    # (zI − Φ)⁻¹Γ for every frequency at once (batched solve)
    mats = z[:, None, None] * np.eye(3)[None, :, :] - ad[None, :, :]
    rhs = np.broadcast_to(bd.astype(complex), (len(z), 3))[..., None]
    x = np.linalg.solve(mats, rhs)[..., 0]
    p_w, p_t = x[:, 1], x[:, 2]
    return p_w, p_t


def _plant_matrices(params: RigParams, eta: float) -> tuple[np.ndarray, np.ndarray]:
    """(Φ, Γ) of the ZOH slave plant, state (i, ω2, θ2), input e_sup."""
    k, n = params.torque_constant_nm_per_a, params.gear_ratio_2
    r, l_ = params.loop_resistance_ohm, params.loop_inductance_h
    j, b = params.terminal_inertia_kg_m2(2), params.terminal_viscous_nm_s_rad(2)
    a = np.array([[-r / l_, -k * n / l_, 0.0], [eta * n * k / j, -b / j, 0.0], [0.0, 1.0, 0.0]])
    aug = np.zeros((4, 4))
    aug[:3, :3] = a
    aug[0, 3] = 1.0 / l_
    e = expm(aug * DT)
    return e[:3, :3], e[:3, 3]


def _closed_loop_radius(
    params: RigParams,
    gains: ControllerGains,
    *,
    eta: float,
    error_scale: float,
    estimator_cutoff_hz: float,
    derivative_cutoff_hz: float,
    delay_ticks: int,
) -> tuple[float, float]:
    """Largest closed-loop pole modulus (< 1 ⇔ stable) and that pole's frequency (Hz).

    The tick of plant + controller (+ estimator, + delay line) is linear, so its
    transition matrix is built column by column by applying one tick to each
    unit state; its spectral radius decides stability.
    """
    ad, bd = _plant_matrices(params, eta)
    g = gains
    a_d = lowpass_coefficient(derivative_cutoff_hz, DT)
    a_v = lowpass_coefficient(estimator_cutoff_hz, DT) if estimator_cutoff_hz > 0 else 0.0
    k_v = params.supply_voltage_v * error_scale
    n_state = 3 + 8 + delay_ticks

    def tick(x: np.ndarray) -> np.ndarray:
        plant = x[:3]
        iw, it, dw, pw, dt_, pt, west, pth = x[3:11]
        queue = x[11:]
        theta = plant[2]
        if estimator_cutoff_hz > 0:
            west = west + a_v * ((theta - pth) / DT - west)
            omega_m = west
        else:
            omega_m = plant[1]
            west = 0.0  # unused without the estimator (eigenvalue 0, not a spurious 1)
        pth = theta if estimator_cutoff_hz > 0 else 0.0
        e_w, e_t = -omega_m, -theta
        iw += e_w * DT
        it += e_t * DT
        dw += a_d * ((omega_m - pw) / DT - dw)
        dt_ += a_d * ((theta - pt) / DT - dt_)
        pw, pt = omega_m, theta
        alpha = g.kp_omega * (e_w + g.ki_omega * iw - g.kd_omega * dw) + g.kp_theta * (
            e_t + g.ki_theta * it - g.kd_theta * dt_
        )
        v = k_v * alpha
        if delay_ticks:
            applied = queue[-1]
            queue = np.r_[v, queue[:-1]]
        else:
            applied = v
        out = np.empty(n_state)
        out[:3] = ad @ plant + bd * applied
        out[3:11] = (iw, it, dw, pw, dt_, pt, west, pth)
        out[11:] = queue
        return out

    m = np.column_stack([tick(col) for col in np.eye(n_state)])
    return _radius_and_frequency(np.linalg.eigvals(m))


def _radius_and_frequency(eig: np.ndarray) -> tuple[float, float]:
    """Spectral radius (structural eigenvalue at 1 removed) and its pole's frequency (Hz)."""
    # The two integrators admit a line of equilibria (Kp_ω·Ki_ω·∫e_ω + Kp_θ·Ki_θ·∫e_θ = 0
    # at rest): one eigenvalue is exactly 1 by structure and is not an instability.
    at_one = int(np.argmin(np.abs(eig - 1.0)))
    if abs(eig[at_one] - 1.0) < 1e-6:
        eig = np.delete(eig, at_one)
    top = int(np.argmax(np.abs(eig)))
    return float(abs(eig[top])), float(abs(np.angle(eig[top])) / (2 * np.pi * DT))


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

    def radius(scale: float) -> tuple[float, float]:
        return _closed_loop_radius(
            params,
            g,
            eta=eta,
            error_scale=error_scale * scale,
            estimator_cutoff_hz=estimator_cutoff_hz,
            derivative_cutoff_hz=derivative_cutoff_hz,
            delay_ticks=delay_ticks,
        )

    r0, _ = radius(1.0)
    out["closed_loop_pole_radius"] = r0
    out["closed_loop_stable"] = r0 < 1.0
    if r0 < 1.0:
        # Gain margin = the loop-gain factor at which a closed-loop pole reaches the unit
        # circle (bisection on the exact closed-loop tick). This also catches the crossing
        # at the Nyquist frequency, where L(z) is real and a phase-crossover search on a
        # grid below 500 Hz sees nothing.
        lo, hi = 1.0, 2.0
        while radius(hi)[0] < 1.0 and hi < 1e4:
            lo, hi = hi, hi * 2.0
        for _ in range(30):  # 2^-30 of the bracket's log-width: far below 0.01 dB
            mid = math.sqrt(lo * hi)
            if radius(mid)[0] < 1.0:
                lo = mid
            else:
                hi = mid
        out["gain_margin_db"] = 20.0 * math.log10(lo) if hi < 1e4 else math.inf
        out["phase_crossover_hz"] = radius(hi)[1] if hi < 1e4 else math.nan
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
    forearm = loop_margins(params.with_changes(limb_inertia_kg_m2_2=0.065))
    # +0.05 kg·m² on the slave reproduces the paper's phase margin and crossover
    inertia_fit = loop_margins(params.with_changes(limb_inertia_kg_m2_2=0.05))
    return _jsonable(
        {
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
            "with_forearm_on_slave": forearm,  # + 0.065 kg·m² forearm on the slave handle
            "slave_inertia_plus_0_05": inertia_fit,
            "gains_per_degree": per_degree,
            "gains_motor_side": motor_side,
        }
    )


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
    substeps: int = 2,
) -> dict[str, Any]:
    """SPEC §1.2 item 7: the frequency above which the slave no longer mirrors the master."""
    params = bench_params(66, 66, substeps=substeps)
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
    return _jsonable(
        {
            "limit_hz": limit,
            "paper_limit_hz": 30,
            "criterion": "lowest frequency with |1 - omega2/omega1| >= 1/sqrt(2), slave unloaded",
            "amplitude_dps": amplitude_dps,
            "accel_at_limit_dps2": amplitude_dps * 2 * math.pi * limit,
            "sweep": rows,
        }
    )


def _jsonable(value: dict[str, Any]) -> dict[str, Any]:
    """Strict JSON: non-finite floats (undefined margins of an unstable loop) become None."""
    out: dict[str, Any] = _clean(value)
    return out


def _clean(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
