"""Validation experiments (SPEC §1.2): each meets its target, with short durations.

The full-length figures are in docs/validation.md; here the runs are shortened
(durations are parameters) to keep the whole file well under 20 s.
"""

from __future__ import annotations

import json
import math

import pytest

from gateway.experiments import (
    EXPERIMENTS,
    energy_recycling,
    force_sensing,
    frequency_limit,
    gear_combinations,
    stability_margins,
    steady_state,
    tracking_precision,
)
from gateway.experiments.bench import bench_params
from gateway.experiments.force import force_sensing_run, lambda_from_record

SHORT = 2.5  # s of simulated time per bench run


def test_registry_names() -> None:
    expected = {
        "gear-combinations",
        "force-sensing",
        "steady-state",
        "energy-recycling",
        "tracking-precision",
        "stability-margins",
        "frequency-limit",
    }
    assert expected <= set(EXPERIMENTS)
    assert all(callable(f) for f in EXPERIMENTS.values())


def test_gear_combinations_order_and_ratios() -> None:
    out = gear_combinations(duration_s=SHORT)
    json.dumps(out, allow_nan=False)
    lam = {(p["n_master"], p["n_slave"]): p["lambda_t"] for p in out["pairs"]}
    assert [(p["n_master"], p["n_slave"]) for p in out["pairs"]] == [
        (66, 66), (66, 43), (43, 66), (43, 43)
    ]  # fmt: skip
    assert {p["paper_lambda_t"] for p in out["pairs"]} == {2.442, 1.534, 1.498, 0.862}
    # ordering (66,43) > (66,66) ≈ (43,43) > (43,66)
    assert lam[(66, 43)] > lam[(66, 66)] > lam[(43, 66)]
    assert lam[(66, 43)] > lam[(43, 43)] > lam[(43, 66)]
    assert lam[(66, 66)] == pytest.approx(lam[(43, 43)], rel=0.05)
    # λ_T(Nm,Ns)/λ_T(N,N) within 15 % of Nm/Ns, against either equal-gear rig
    for nm, ns in ((66, 43), (43, 66)):
        for n in (nm, ns):
            assert lam[(nm, ns)] / lam[(n, n)] == pytest.approx(nm / ns, rel=0.15)
    # Table V trends (experiment 2, 500 g at 100 °/s): a larger master gear needs more
    # input power and less supplementary power ([LI] Eq. 9), and lowers η_sys
    pw = {(p["n_master"], p["n_slave"]): p for p in out["pairs"]}
    assert pw[(66, 43)]["p_sup_w"] < pw[(66, 66)]["p_sup_w"] < pw[(43, 66)]["p_sup_w"]
    assert pw[(66, 43)]["p_sup_w"] < pw[(43, 43)]["p_sup_w"] < pw[(43, 66)]["p_sup_w"]
    assert min(pw[(66, 66)]["p_in_w"], pw[(66, 43)]["p_in_w"]) > max(
        pw[(43, 66)]["p_in_w"], pw[(43, 43)]["p_in_w"]
    )
    assert max(pw[(66, 66)]["eta_sys_pct"], pw[(66, 43)]["eta_sys_pct"]) < min(
        pw[(43, 66)]["eta_sys_pct"], pw[(43, 43)]["eta_sys_pct"]
    )


def test_force_sensing_matches_eq3_and_is_constant() -> None:
    out = force_sensing(duration_s=SHORT)
    json.dumps(out, allow_nan=False)
    assert set(out) >= {"lambda_t", "lambda_t_max_change", "paper_lambda_t"}
    assert out["paper_lambda_t"] == 1.626
    assert out["lambda_t"] == pytest.approx((66 / 66) / (0.7 * 0.7), rel=0.03)
    assert out["lambda_t_max_change"] < 0.1  # approximately constant over the load range
    # with the paper-implied efficiency the paper's figure is reproduced
    params = bench_params(66, 66, gear_efficiency_1=0.784, gear_efficiency_2=0.784)
    rec, times = force_sensing_run(params, SHORT)
    assert lambda_from_record(rec, times)["lambda_t"] == pytest.approx(1.626, rel=0.03)


def test_steady_state_eq39() -> None:
    out = steady_state(duration_s=1.0)
    json.dumps(out, allow_nan=False)
    assert out["t_in_nm"] == 2.0 and out["t_out_nm"] == 1.0 and out["paper_nt_m_nm"] == 1.5
    assert out["nt_m_nm"] == pytest.approx(1.5, rel=0.05)
    assert out["max_velocity_gap_dps"] < 2.0  # tracking achieved
    assert not out["full_model_moves"]  # 2 N·m cannot drive 1 N·m through η = 0.7 gears
    assert out["full_model_moving_nt_m_nm"] == pytest.approx(
        out["full_model_moving_theory_nt_m_nm"], rel=0.02
    )
    assert out["full_model_moving_nt_m_nm"] < out["full_model_moving_eq39_nt_m_nm"]


def test_energy_recycling() -> None:
    out = energy_recycling(duration_s=4.0)
    json.dumps(out, allow_nan=False)
    assert 0.0 < out["p_sup_w"] < out["p_m_w"]
    gap_without = out["velocity_gap_without_sup_dps"]
    gap_with = out["velocity_gap_with_sup_dps"]
    assert gap_without > 5.0  # the master drives the slave, but lagging
    assert abs(gap_with) < 0.05 * gap_without
    assert out["recycling_efficiency_pct"] > 0.0  # [LI] Eq. 13
    # [LI] Fig. 3-21: the supplied voltage matches the EMF gap it replaces
    assert out["e_sup_with_v"] == pytest.approx(out["armature_voltage_gap_without_sup_v"], rel=0.1)


def test_tracking_precision() -> None:
    out = tracking_precision(duration_s=SHORT)
    json.dumps(out, allow_nan=False)
    assert out["max_position_error_deg"] <= out["paper_max_position_error_deg"]
    # the true velocity error is near the paper's; the measured one carries the
    # encoder quantisation (one count per ms = 2.7 °/s), see docs/validation.md
    assert out["true_max_velocity_error_dps"] < 1.5 * out["paper_max_velocity_error_dps"]
    assert out["max_velocity_error_dps"] < 3.0


def test_stability_margins() -> None:
    out = stability_margins()
    json.dumps(out, allow_nan=False)
    assert out["paper_gain_margin_db"] == 13.0 and out["paper_phase_margin_deg"] == 54.3
    assert "rad" in out["units"]
    assert out["gain_margin_db"] == pytest.approx(13.0, abs=3.0)
    assert 30.0 < out["phase_margin_deg"] < 90.0
    assert 4.0 < out["gain_crossover_hz"] < 8.0  # SPEC: crosses over near 5 Hz
    assert out["as_built"]["closed_loop_stable"]
    # the other unit readings make the published gains unstable
    assert not out["gains_per_degree"]["closed_loop_stable"]
    assert not out["gains_motor_side"]["closed_loop_stable"]


def test_frequency_limit() -> None:
    out = frequency_limit(freqs_hz=(2, 5, 10, 20, 40))
    json.dumps(out, allow_nan=False)
    assert out["paper_limit_hz"] == 30
    assert 5.0 < out["limit_hz"] < 40.0
    errors = [row["mirror_error"] for row in out["sweep"]]
    assert errors == sorted(errors)  # mirroring degrades with frequency


def test_experiment_figures_converge_when_the_step_is_halved() -> None:
    """Halving the physics sub-step changes every headline figure by < 1 %.

    Not the extremes of the quantisation-driven jitter (true max velocity error,
    λ_T range): which count edge lands in which step moves them by up to ~10 %.
    """

    def figures(substeps: int) -> list[float]:
        fs = force_sensing(2.0, substeps=substeps)
        tp = tracking_precision(2.0, substeps=substeps)
        ss = steady_state(1.0, substeps=substeps)
        er = energy_recycling(3.0, substeps=substeps)
        fl = frequency_limit(freqs_hz=(5, 10, 20), substeps=substeps)
        return [
            fs["lambda_t"],
            tp["max_position_error_deg"],
            tp["max_velocity_error_dps"],
            ss["nt_m_nm"],
            ss["full_model_moving_nt_m_nm"],
            er["p_sup_w"],
            er["p_m_w"],
            er["velocity_gap_without_sup_dps"],
            fl["limit_hz"],
        ]

    for coarse, fine in zip(figures(2), figures(4), strict=True):
        assert math.isfinite(coarse)
        assert coarse == pytest.approx(fine, rel=0.01)
