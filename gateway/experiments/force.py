"""Force sensing, gear combinations and tracking precision ([LI] §3.3.4B–C, SPEC §1.2 1, 2, 5).

One bench run per gear pair: the driving motor holds the master terminal at
100 °/s, the slave terminal gets a rising resistant torque (with a small
fluctuation, like the operator's hand in [LI] Fig. 3-22), the tracking
controller supplies e_sup. The force sensing coefficient is [LI] Eq. 16::

    λ_T^k = (T_in^k − T_in^0) / (T_out^k − T_out^0)

with T^0 the no-load torques measured at speed before the load is applied,
T^k the transducer readings (50 ms moving average against their noise).
Theory ([LI] Eq. 3): λ_T = (N_m/N_s)/(η_m·η_s) at constant velocity, because the
no-load and inertial torques cancel in the differences.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gateway.experiments.bench import (
    Bench,
    BenchRecord,
    bench_params,
    moving_average,
    ramp,
    run_bench,
)
from gateway.rig.sim.params import RigParams

__all__ = [
    "PAPER_GEAR_LAMBDA",
    "PAPER_GEAR_POWER",
    "force_sensing",
    "force_sensing_run",
    "gear_combinations",
    "gear_powers",
    "lambda_from_record",
    "tracking_precision",
]

#: [LI] Table V, experiment 2 (500 g at 100 °/s): P_in (W), P_sup (W), η_sys (%).
PAPER_GEAR_POWER: dict[tuple[int, int], tuple[float, float, float]] = {
    (66, 66): (1.265, 0.330, 5.481),
    (66, 43): (1.302, 0.196, 5.468),
    (43, 66): (0.771, 0.443, 7.338),
    (43, 43): (0.788, 0.344, 7.412),
}

LOAD_500G_NM = 0.0492  # [LI] §3.3.4A: 500 g → 0.0492 N·m

#: [LI] Table V: λ_T per (N_m, N_s).
PAPER_GEAR_LAMBDA: dict[tuple[int, int], float] = {
    (66, 66): 1.534,
    (66, 43): 2.442,
    (43, 66): 0.862,
    (43, 43): 1.498,
}

VELOCITY_RAD_S = math.radians(100.0)  # [LI] §3.3.4B: 100 °/s


def force_sensing_run(
    params: RigParams, duration_s: float = 5.0, load_max_nm: float = 1.0
) -> tuple[BenchRecord, dict[str, float]]:
    """Run the force-sensing bench; return the record and the phase times (s).

    Timeline (scaled to ``duration_s``): spin up to 100 °/s in 10 %, settle
    until 30 % (T^0 window 20–30 %), resistant torque rises to ``load_max_nm``
    by 80 % with a ±5 % fluctuation at 1.7 Hz, held to the end.
    """
    d = duration_s
    times = {"t_speed": 0.1 * d, "t0_from": 0.2 * d, "t_load": 0.3 * d, "t_full": 0.8 * d}
    rise = ramp(times["t_load"], times["t_full"], 0.0, load_max_nm)

    def load(t: float) -> float:
        base = rise(t)
        if times["t_load"] < t < times["t_full"]:
            base += 0.05 * load_max_nm * math.sin(2 * math.pi * 1.7 * (t - times["t_load"]))
        return max(base, 0.0)

    bench = Bench(omega_ref=ramp(0.0, times["t_speed"], 0.0, VELOCITY_RAD_S), load=load)
    return run_bench(params, bench, duration_s), times


def lambda_from_record(rec: BenchRecord, times: dict[str, float]) -> dict[str, float]:
    """[LI] Eq. 16 on the transducer channels: mean λ_T, its relative range, the LSQ slope."""
    t_in = moving_average(rec.torque_1, 50)
    t_out = moving_average(-rec.torque_2, 50)  # resistant torque, positive
    base = (rec.t_s >= times["t0_from"]) & (rec.t_s < times["t_load"])
    t_in0, t_out0 = float(t_in[base].mean()), float(t_out[base].mean())
    d_out = t_out - t_out0
    # ratio only where ΔT_out is well clear of the transducer noise (≥ 20 % of its peak)
    sel = (rec.t_s >= times["t_load"]) & (d_out > 0.2 * float(d_out.max()))
    lam = (t_in[sel] - t_in0) / d_out[sel]
    loaded = rec.t_s >= times["t0_from"]
    slope = float(np.polyfit(t_out[loaded], t_in[loaded], 1)[0])
    mean = float(lam.mean())
    return {
        "lambda_t": mean,
        "lambda_t_max_change": float((lam.max() - lam.min()) / mean),
        "lambda_t_fit": slope,
        "t_in0_nm": t_in0,
        "t_out0_nm": t_out0,
    }


def _theory(params: RigParams) -> float:
    """[LI] Eq. 3 with master = side 1."""
    return (params.gear_ratio_1 / params.gear_ratio_2) / (
        params.gear_efficiency_1 * params.gear_efficiency_2
    )


def force_sensing(duration_s: float = 5.0, substeps: int = 2) -> dict[str, Any]:
    """SPEC §1.2 item 1: λ_T at 100 °/s with a rising resistant torque, 66:66."""
    params = bench_params(66, 66, substeps=substeps)
    rec, times = force_sensing_run(params, duration_s)
    lam = lambda_from_record(rec, times)
    eta_fit = math.sqrt(1.0 / 1.626)  # equal η that would give the paper's figure (Eq. 3)
    # The paper's bench also had about half our no-load torque (T_in^0 = 0.665 N·m):
    # with η = 0.784 and T0 = 3.3 mN·m both figures are reproduced.
    fit = bench_params(
        66,
        66,
        gear_efficiency_1=eta_fit,
        gear_efficiency_2=eta_fit,
        no_load_torque_nm=3.3e-3,
        substeps=substeps,
    )
    rec_fit, times_fit = force_sensing_run(fit, duration_s)
    lam_fit = lambda_from_record(rec_fit, times_fit)
    return {
        "lambda_t": lam["lambda_t"],
        "lambda_t_max_change": lam["lambda_t_max_change"],
        "paper_lambda_t": 1.626,
        "theory_lambda_t": _theory(params),
        "lambda_t_fit": lam["lambda_t_fit"],
        "paper_implied_gear_efficiency": eta_fit,
        "t_in0_nm": lam["t_in0_nm"],  # no-load torques at 100 °/s before the load
        "paper_t_in0_nm": 0.665,
        "t_out0_nm": lam["t_out0_nm"],
        "paper_t_out0_nm": 0.014,
        "paper_fit": {
            "gear_efficiency": eta_fit,
            "no_load_torque_nm": 3.3e-3,
            "lambda_t": lam_fit["lambda_t"],
            "t_in0_nm": lam_fit["t_in0_nm"],
        },
    }


def gear_powers(params: RigParams, duration_s: float) -> dict[str, float]:
    """[LI] Table IV experiment 2: 500 g at 100 °/s; P_in, P_out, P_sup and η_sys (Eq. 20–21)."""
    bench = Bench(
        omega_ref=ramp(0.0, 0.1 * duration_s, 0.0, VELOCITY_RAD_S), load=lambda t: LOAD_500G_NM
    )
    rec = run_bench(params, bench, duration_s)
    sel = rec.t_s >= 0.3 * duration_s
    p_in = float(np.mean(rec.torque_1[sel] * rec.omega_1[sel]))
    p_out = float(np.mean(-rec.torque_2[sel] * rec.omega_2[sel]))
    p_sup = float(np.mean(rec.p_sup_w[sel]))
    return {"p_in_w": p_in, "p_out_w": p_out, "p_sup_w": p_sup,
            "eta_sys_pct": 100.0 * p_out / (p_in + p_sup)}  # fmt: skip


def gear_combinations(duration_s: float = 4.0, substeps: int = 2) -> dict[str, Any]:
    """SPEC §1.2 item 2 ([LI] Table IV/V): λ_T for the four gear pairs.

    Each pair also runs Table IV's experiment 2 (constant 500 g load at 100 °/s)
    for P_in, P_sup and the system efficiency η_sys ([LI] Eq. 20–21).
    """
    lam: dict[tuple[int, int], float] = {}
    powers: dict[tuple[int, int], dict[str, float]] = {}
    for pair in PAPER_GEAR_LAMBDA:
        params = bench_params(*pair, substeps=substeps)
        rec, times = force_sensing_run(params, duration_s, load_max_nm=0.8)
        lam[pair] = lambda_from_record(rec, times)["lambda_t"]
        powers[pair] = gear_powers(params, 0.5 * duration_s)
    pairs = []
    for (nm, ns), paper in PAPER_GEAR_LAMBDA.items():
        pw = powers[(nm, ns)]
        paper_p_in, paper_p_sup, paper_eta = PAPER_GEAR_POWER[(nm, ns)]
        # ratio to the equal-gear rig with the master's gear: ≈ N_m/N_s (Eq. 3)
        ratio = lam[(nm, ns)] / lam[(nm, nm)] if nm != ns else 1.0
        pairs.append(
            {
                "n_master": nm,
                "n_slave": ns,
                "lambda_t": lam[(nm, ns)],
                "paper_lambda_t": paper,
                "theory_lambda_t": (nm / ns) / 0.49,
                "ratio_to_equal_gears": ratio,
                "gear_ratio_quotient": nm / ns,
                "p_in_w": pw["p_in_w"],
                "paper_p_in_w": paper_p_in,
                "p_sup_w": pw["p_sup_w"],
                "paper_p_sup_w": paper_p_sup,
                "eta_sys_pct": pw["eta_sys_pct"],
                "paper_eta_sys_pct": paper_eta,
            }
        )
    return {"pairs": pairs}


def tracking_precision(duration_s: float = 5.0, substeps: int = 2) -> dict[str, Any]:
    """SPEC §1.2 item 5 ([LI] §3.3.4B): max master–slave error at 100 °/s, varying load.

    Errors over the loaded part of the force-sensing run (after the speed has
    settled). The headline figures are what the rig measures (encoder counts
    through the estimator, as dSPACE recorded them); the simulator's true
    errors are given beside them — the velocity figure is dominated by the
    count quantisation (one count per ms = 2.7 °/s at 66:1).
    """
    params = bench_params(66, 66, substeps=substeps)
    rec, times = force_sensing_run(params, duration_s)
    sel = rec.t_s >= times["t0_from"]
    deg = math.degrees
    return {
        "max_position_error_deg": deg(float(np.abs(rec.est_theta_1 - rec.est_theta_2)[sel].max())),
        "max_velocity_error_dps": deg(float(np.abs(rec.est_omega_1 - rec.est_omega_2)[sel].max())),
        "paper_max_position_error_deg": 0.0719,
        "paper_max_velocity_error_dps": 0.5987,
        "true_max_position_error_deg": deg(float(np.abs(rec.theta_1 - rec.theta_2)[sel].max())),
        "true_max_velocity_error_dps": deg(float(np.abs(rec.omega_1 - rec.omega_2)[sel].max())),
    }
