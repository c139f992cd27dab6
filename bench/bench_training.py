"""Benchmark of the science core (training/): prints ONE JSON object.

Budgets (DESIGN.md §4, issue 3): all per-task metrics for a 70 s task at
1 kHz <= 5 ms; reference generation <= 2 ms; exact rank-sum for n <= 10 per
group <= 50 ms. Figures are wall-clock medians and p95 over repeated calls in
one process (noisy shared VM: compare ratios, not absolute numbers).

    .venv/bin/python bench/bench_training.py
"""

from __future__ import annotations

import json
import platform
import statistics
import time
from collections.abc import Callable

import numpy as np

from training.metrics import compute_task_metrics
from training.reference import generate_reference
from training.schemas import TaskParameters
from training.stats import rank_sum_test


def timed(fn: Callable[[], object], repeat: int, warmup: int = 3) -> dict[str, float]:
    for _ in range(warmup):
        fn()
    samples = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        samples.append((time.perf_counter() - t0) * 1e3)
    samples.sort()
    return {
        "median_ms": round(statistics.median(samples), 4),
        "p95_ms": round(samples[int(0.95 * (len(samples) - 1))], 4),
        "min_ms": round(samples[0], 4),
        "runs": repeat,
    }


def main() -> None:
    params = TaskParameters()  # 70 s, 8 °/s, peaks 60/75/50, d = 4°
    ref = generate_reference(params)
    n = len(ref)
    rng = np.random.default_rng(0)
    th2 = ref.theta_ref_rad + np.deg2rad(1.0) * rng.standard_normal(n)
    th1 = th2 + np.deg2rad(0.05) * rng.standard_normal(n)
    w2 = ref.omega_ref_rad_s + np.deg2rad(3.0) * rng.standard_normal(n)
    w1 = w2 + np.deg2rad(0.5) * rng.standard_normal(n)
    torques = {
        "torque_in_nm": 0.6 + 1.6 * rng.random(n),
        "torque_out_nm": rng.random(n),
        "current_a": rng.random(n),
        "duty": 0.1 * rng.random(n),
    }
    args = (ref.t_s, ref.theta_ref_rad, ref.omega_ref_rad_s, th1, th2, w1, w2, ref.band_width_rad)

    metrics = timed(lambda: compute_task_metrics(*args), repeat=100)
    metrics_torque = timed(lambda: compute_task_metrics(*args, torques=torques), repeat=50)
    reference = timed(lambda: generate_reference(params), repeat=100)
    blended = TaskParameters(corner_blend_s=0.5)
    reference_blend = timed(lambda: generate_reference(blended), repeat=50)

    a_tied = rng.integers(0, 6, 10).astype(float)
    b_tied = rng.integers(0, 6, 10).astype(float)
    a_free = rng.standard_normal(10)
    b_free = rng.standard_normal(10)
    rank_tied = timed(lambda: rank_sum_test(a_tied, b_tied), repeat=50)
    rank_free = timed(lambda: rank_sum_test(a_free, b_free), repeat=50)
    assert rank_sum_test(a_tied, b_tied).exact

    def verdict(measured: dict[str, float], goal: float) -> dict[str, object]:
        return {**measured, "goal_ms": goal, "within_goal": measured["median_ms"] <= goal}

    print(
        json.dumps(
            {
                "bench": "training",
                "python": platform.python_version(),
                "numpy": np.__version__,
                "samples_per_task": n,
                "task_metrics_70s_1khz": verdict(metrics, 5.0),
                "task_metrics_70s_1khz_with_torques": verdict(metrics_torque, 5.0),
                "reference_70s_1khz": verdict(reference, 2.0),
                "reference_70s_1khz_corner_blend": verdict(reference_blend, 2.0),
                "rank_sum_exact_10v10_ties": verdict(rank_tied, 50.0),
                "rank_sum_exact_10v10_no_ties": verdict(rank_free, 50.0),
            }
        )
    )


if __name__ == "__main__":
    main()
