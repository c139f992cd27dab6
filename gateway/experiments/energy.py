"""Energy recycling and the tracking steady state ([LI] §3.3.4A, Eq. 13, 17–18, 39; SPEC §1.2 3, 4).

Energy recycling: 66:66, constant 0.0492 N·m load at the slave (the paper's
500 g), the driving motor accelerates the master at 1 °/s² around 100 °/s. Two
runs: motors connected directly (bridge enabled at α = 0, no e_sup — see
``gateway.rig.sim.physics`` on why a *disabled* bridge is a different state)
and with the tracking controller supplying e_sup. Powers per [LI] Eq. 17:
P_M = i·e_s (slave electromagnetic power), P_sup = α·U_s·i.

Steady state: the appendix model of [LI] (η = 1, viscous friction only, equal
gears, step torques T_in = 2 N·m at the master and T_out = 1 N·m resisting at the
slave, tracking achieved) gives N·T_M = (T_in + T_out)/2 (Eq. 39). With gearhead
efficiency the same balance of accelerations gives
N·T_M = (T_in + T_out)/(η + 1/η): the back-driven master passes only N·T_M/η of
its handle torque to the loop and the driving slave delivers η·N·T_M.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gateway.experiments.bench import Assist, Bench, bench_params, run_bench
from gateway.experiments.force import LOAD_500G_NM
from gateway.rig.sim.params import RigParams

__all__ = ["energy_recycling", "steady_state", "steady_state_value"]


def energy_recycling(duration_s: float = 10.0, substeps: int = 2) -> dict[str, Any]:
    """SPEC §1.2 item 3: with e_sup P_sup < P_M and a much smaller velocity gap."""
    params = bench_params(66, 66, substeps=substeps)
    v_start = math.radians(100.0) - math.radians(1.0) * duration_s * 0.5
    spin_up = 0.5

    def omega_ref(t: float) -> float:
        # spin up, then accelerate at 1 °/s² through 100 °/s ([LI] §3.3.4A)
        if t < spin_up:
            return v_start * t / spin_up
        return v_start + math.radians(1.0) * (t - spin_up)

    results = {}
    for assist in (Assist.DIRECT, Assist.CONTROLLER):
        bench = Bench(omega_ref=omega_ref, load=lambda t: LOAD_500G_NM)
        rec = run_bench(params, bench, duration_s, assist=assist)
        sel = rec.t_s >= 0.2 * duration_s
        k_n2 = params.torque_constant_nm_per_a * params.gear_ratio_2
        k_n1 = params.torque_constant_nm_per_a * params.gear_ratio_1
        e_s = k_n2 * rec.omega_2  # [LI] Eq. 18
        e_m = k_n1 * rec.omega_1
        results[assist] = {
            "p_m_w": float(np.mean(rec.current_a[sel] * e_s[sel])),
            "p_sup_w": float(np.mean(rec.p_sup_w[sel])),
            "gap_dps": math.degrees(float(np.mean(rec.omega_1[sel] - rec.omega_2[sel]))),
            "emf_gap_v": float(np.mean(e_m[sel] - e_s[sel])),
            "e_sup_v": float(np.mean(rec.alpha[sel])) * params.supply_voltage_v,
        }
    direct, ctrl = results[Assist.DIRECT], results[Assist.CONTROLLER]
    return {
        "p_sup_w": ctrl["p_sup_w"],
        "p_m_w": ctrl["p_m_w"],
        "velocity_gap_without_sup_dps": direct["gap_dps"],
        "velocity_gap_with_sup_dps": ctrl["gap_dps"],
        # [LI] Fig. 3-21: the e_sup the controller applies ≈ the EMF gap without it
        "armature_voltage_gap_without_sup_v": direct["emf_gap_v"],
        "e_sup_with_v": ctrl["e_sup_v"],
        "p_m_without_sup_w": direct["p_m_w"],
        # [LI] Eq. 13: η_E = (P_M,s − P_sup)/P_M,s
        "recycling_efficiency_pct": 100.0 * (ctrl["p_m_w"] - ctrl["p_sup_w"]) / ctrl["p_m_w"],
    }


def steady_state_value(
    params: RigParams, duration_s: float, t_in: float, t_out: float
) -> dict[str, float]:
    """Step torques on the bench, controller on; N·T_M = N·kM·i over the last 20 %."""
    bench = Bench(drive_torque=lambda t: t_in, load=lambda t: t_out)
    rec = run_bench(params, bench, duration_s)
    sel = rec.t_s >= 0.8 * duration_s
    n_tm = params.gear_ratio_1 * params.torque_constant_nm_per_a * rec.current_a[sel]
    return {
        "nt_m_nm": float(np.mean(n_tm)),
        "velocity_gap_dps": math.degrees(float(np.max(np.abs(rec.omega_1 - rec.omega_2)[sel]))),
        "omega_end_rad_s": float(rec.omega_1[-1]),
    }


def steady_state(duration_s: float = 1.5, substeps: int = 2) -> dict[str, Any]:
    """SPEC §1.2 item 4: [LI] Eq. 39 in the appendix configuration and the full model.

    The full model is run with the same step torques. With η = 0.7 and the
    no-load torques it cannot move: the master needs
    T_in > (T_out + N·T0)/η² + N·T0 ≈ 3.3 N·m to drive a 1 N·m resistance, so the
    handles stall and Eq. 39 (which presumes motion) does not apply. A second
    full-model run with T_in = 4 N·m moves and shows the efficiency effect:
    N·T_M = (T_in + T_out)/(η + 1/η) instead of (T_in + T_out)/2.
    """
    t_in, t_out = 2.0, 1.0
    appendix = bench_params(
        66,
        66,
        gear_efficiency_1=1.0,
        gear_efficiency_2=1.0,
        no_load_torque_nm=0.0,
        substeps=substeps,
    )
    full = bench_params(66, 66, substeps=substeps)
    a = steady_state_value(appendix, duration_s, t_in, t_out)
    f = steady_state_value(full, duration_s, t_in, t_out)
    t_in_moving = 4.0
    m = steady_state_value(full, duration_s, t_in_moving, t_out)
    eta = full.gear_efficiency_1
    nt0 = full.gear_ratio_1 * full.no_load_torque_nm
    breakaway = (t_out + nt0) / (eta * eta) + nt0
    moves = abs(f["omega_end_rad_s"]) > 0.05
    return {
        "t_in_nm": t_in,
        "t_out_nm": t_out,
        "nt_m_nm": a["nt_m_nm"],
        "paper_nt_m_nm": 1.5,
        "full_model_nt_m_nm": f["nt_m_nm"],
        "full_model_moves": moves,
        "full_model_breakaway_t_in_nm": breakaway,
        "full_model_moving_t_in_nm": t_in_moving,
        "full_model_moving_nt_m_nm": m["nt_m_nm"],
        "full_model_moving_eq39_nt_m_nm": (t_in_moving + t_out) / 2.0,
        "full_model_moving_theory_nt_m_nm": (t_in_moving + t_out) / (eta + 1.0 / eta),
        "explanation": (
            "Eq. 39 assumes ideal gears and no no-load torque. In the full model the "
            "back-driven master passes only N·T_M/η of its handle torque and the driving "
            f"slave delivers η·N·T_M, so T_in = {t_in:g} N·m cannot drive T_out = {t_out:g} N·m "
            f"(breakaway needs {breakaway:.2f} N·m with the no-load torques): the handles "
            f"{'move' if moves else 'stall'} and N·T_M = {f['nt_m_nm']:.3f} N·m is a static "
            "balance (the modelled gear is lossless at rest). Moving, at "
            f"T_in = {t_in_moving:g} N·m, N·T_M = (T_in + T_out)/(η + 1/η) = "
            f"{m['nt_m_nm']:.3f} N·m instead of Eq. 39's {(t_in_moving + t_out) / 2:.3f} N·m; "
            "the Coulomb no-load torques are equal on both sides and cancel."
        ),
        "max_velocity_gap_dps": a["velocity_gap_dps"],
    }
