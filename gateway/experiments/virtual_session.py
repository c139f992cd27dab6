"""A simulated training phase: SimRig + controller + safety + VirtualSubject (SPEC §9).

Runs N tasks un-paced (as fast as the CPU allows, simulated time in exact 1 ms
steps), computes the SPEC §7 per-task metrics with the same
``training.metrics.compute_task_metrics`` the backend uses, and reports the
phase's first-to-last training effect ([LI] Table VI: last − first).

Each tick is the gateway's own :class:`gateway.engine.TickEngine` (read →
estimate → control → safety → write → publish) in fast, un-paced mode; the
metrics use the ring's recorded angles and rates, i.e. the *estimates* (what a
real rig's recording holds), not the simulator's hidden truth.

Defaults are the quick protocol: 7 tasks of 70 s, active-assisted,
left-to-right, bimanual; task 1 and task 7 share one reference, the tasks
between vary peaks (``training.reference.generate_task_set``). A 2 s settle
between tasks stands in for the 30 s rest (the virtual subject does not tire;
nothing in the model depends on the rest's length).

CLI: ``python -m gateway.experiments.virtual_session --tasks 7 --duration 70``
prints the result as JSON.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import asdict
from typing import Any

import numpy as np

from gateway.control.controller import ControllerGains
from gateway.control.safety import SafetyLimits
from gateway.engine import DriveMode, LoadReference, PreparedReference, StartTask, TickEngine
from gateway.loop.scheduler import LoopMode
from gateway.rig.sim.params import RigParams
from gateway.rig.sim.rig import SimRig
from gateway.rig.sim.subject import (
    SubjectConfig,
    VirtualSubject,
    active_terminal,
    gravity_from_params,
    mode_value,
)
from training.metrics import compute_task_metrics
from training.reference import generate_reference, generate_task_set
from training.schemas import TaskParameters

__all__ = ["quick_task", "rig_params_for_pattern", "run_virtual_phase"]

#: Metrics compared first vs last (SPEC §7 "training effect of a phase").
EFFECT_KEYS = (
    "score",
    "theta_bar_deg",
    "theta_sd_deg",
    "omega_sd_dps",
    "theta_md_deg",
    "omega_md_dps",
    "theta_rms_deg",
)


def quick_task(duration_s: float = 70.0, **changes: Any) -> TaskParameters:
    """The default task (SPEC §5: 8 °/s, peaks 60/75/50°, band 4°) fitted to ``duration_s``.

    Below the 54 s the default peaks need, the peaks are scaled down so the
    three periods fit with the minimum dwell; below ~14 s a single period is
    used (our choice, for short tests).
    """
    base = TaskParameters(**changes) if changes else TaskParameters()
    lead = min(base.lead_in_s, 0.1 * duration_s)
    peaks = list(base.peaks_deg)
    b = base.base_angle_deg
    if duration_s < 14.0:
        peaks = [b + (max(peaks, key=lambda p: abs(p - b)) - b)]
    # Ramp time available with the minimum dwells, keeping 10 % for longer dwells.
    ramp_time = 0.9 * (duration_s - lead - 2.0 * len(peaks) * base.min_dwell_s)
    need = sum(2.0 * abs(p - b) / base.speed_dps for p in peaks)
    if ramp_time <= 0.0:
        raise ValueError(f"duration_s={duration_s:g} too short for a task")
    if need > ramp_time:
        scale = ramp_time / need
        peaks = [b + round((p - b) * scale * 2.0) / 2.0 for p in peaks]
    return TaskParameters.model_validate(
        {**base.model_dump(), "duration_s": duration_s, "lead_in_s": lead, "peaks_deg": peaks}
    )


def rig_params_for_pattern(params: RigParams, pattern: object, direction: object) -> RigParams:
    """Unilateral: the free handle carries no forearm (no limb inertia or weight)."""
    if mode_value(pattern) != "unilateral":
        return params
    free = 3 - active_terminal(direction)
    return params.with_changes(**{f"limb_mass_kg_{free}": 0.0, f"limb_inertia_kg_m2_{free}": 0.0})


def run_virtual_phase(
    n_tasks: int = 7,
    duration_s: float = 70.0,
    *,
    mode: object = "active-assisted",
    direction: object = "left-to-right",
    pattern: object = "bimanual",
    seed: int = 0,
    subject: SubjectConfig | None = None,
    rig_params: RigParams | None = None,
    base_task: TaskParameters | None = None,
    practice_runs: int = 0,
    settle_s: float = 2.0,
    rom_deg: tuple[float, float] = (-10.0, 110.0),
    measured_side: int | None = None,
    gains: ControllerGains | None = None,
) -> dict[str, Any]:
    """Run one simulated phase and return per-task metrics and the first-to-last effect.

    ``seed`` seeds the task set and (unless ``subject`` is given) the subject;
    the same arguments give the same result. ``practice_runs`` repeats task 1
    unrecorded first (they count as practice for the learning model).
    ``measured_side`` defaults to the slave, i.e. the terminal opposite the
    active limb ([LI] §4.1.5 scores the slave terminal).

    Returns ``{"config": {...}, "tasks": [{"task": k, "score": ..., "theta_sd_deg":
    ..., ..., "fault": None | str}], "first_to_last": {metric: {"first", "last",
    "change"}}}`` with change = last − first (SPEC §7).
    """
    if n_tasks < 1:
        raise ValueError("n_tasks must be at least 1")
    base = base_task if base_task is not None else quick_task(duration_s)
    tasks = generate_task_set(base, n_tasks, seed, rom_deg[0], rom_deg[1])
    params = rig_params_for_pattern(rig_params or RigParams(seed=seed), pattern, direction)
    cfg = subject if subject is not None else SubjectConfig(seed=seed)
    vs = VirtualSubject(cfg, gravity_torque=gravity_from_params(params))
    rig = SimRig(params, vs)
    dt = rig.dt_s
    margin = 20.0  # the supervisor's ROM is wider than the task's (our choice)
    longest = max(round(tp.duration_s / dt) for tp in tasks)
    engine = TickEngine(
        rig,
        dt_s=dt,
        mode=LoopMode.FAST,
        limits=SafetyLimits.from_rom_deg(rom_deg[0] - margin, rom_deg[1] + margin),
        gains=gains,
        drive_mode=DriveMode.ASSISTED,
        ring_capacity=max(1 << 16, longest + 1024),  # a whole task stays in the ring
    )
    engine.open()
    side = measured_side if measured_side is not None else 3 - active_terminal(direction)
    settle_ticks = round(settle_s / dt)
    if settle_ticks:
        engine.run(max_ticks=settle_ticks)
    results: list[dict[str, Any]] = []
    schedule = [(None, tasks[0])] * practice_runs + list(enumerate(tasks, start=1))
    for number, tp in schedule:
        ref = generate_reference(tp, rate_hz=1.0 / dt)
        n = len(ref)
        engine.submit(LoadReference(PreparedReference.from_reference(ref, f"task {number}")))
        engine.submit(StartTask())
        # The engine starts indexing the reference at the next tick, whose limb
        # torques the rig asks for at the current simulated time.
        vs.set_task(ref, mode, direction, pattern, t_start_s=rig.t_s)
        learned = vs.learned
        cursor = engine.ring.count
        engine.run(max_ticks=n)
        cols = engine.ring.read_since(cursor).columns
        vs.end_task()
        fault = engine.fault
        if number is None:
            if fault is not None:
                break
            if settle_ticks:
                engine.run(max_ticks=settle_ticks)
            continue
        # Samples up to the trip (the rest had the handles free): a task cut
        # short is kept and marked (DESIGN §1), not dropped.
        done = n
        if fault is not None:
            codes = cols["fault_code"]
            tripped = np.flatnonzero(codes != 0)
            done = int(tripped[0]) if tripped.size else n
        row: dict[str, Any] = {"task": number}
        if done >= 2:
            m = compute_task_metrics(
                ref.t_s[:done],
                ref.theta_ref_rad[:done],
                ref.omega_ref_rad_s[:done],
                cols["theta_1_rad"][:done],
                cols["theta_2_rad"][:done],
                cols["omega_1_rad_s"][:done],
                cols["omega_2_rad_s"][:done],
                ref.band_width_rad,
                measured_side=side,
            )
            row.update(m.to_dict())
            row["max_current_a"] = float(np.max(np.abs(cols["current_a"][:done])))
            row["max_accel_dps2"] = math.degrees(
                float(
                    np.max(
                        np.abs(
                            np.concatenate(
                                (cols["accel_1_rad_s2"][:done], cols["accel_2_rad_s2"][:done])
                            )
                        )
                    )
                )
            )
        row["peaks_deg"] = list(tp.peaks_deg)
        row["learned"] = asdict(learned)
        row["fault"] = (
            None if fault is None else (f"{fault.reason} ({fault.detail}) at t={fault.t_s:.3f} s")
        )
        row["completed"] = done == n
        results.append(row)
        if fault is not None:
            break  # a latched fault needs a therapist; the phase stops here
        if settle_ticks:
            engine.run(max_ticks=settle_ticks)
    engine.close()
    return {
        "config": {
            "n_tasks": n_tasks,
            "duration_s": duration_s,
            "mode": mode_value(mode),
            "direction": mode_value(direction),
            "pattern": mode_value(pattern),
            "seed": seed,
            "practice_runs": practice_runs,
            "measured_side": side,
            "subject": cfg.model_dump(),
        },
        "tasks": results,
        "first_to_last": _first_to_last(results),
    }


def _first_to_last(rows: list[dict[str, Any]]) -> dict[str, dict[str, float]]:
    """last − first per metric (SPEC §7); empty when fewer than two scored tasks."""
    scored = [r for r in rows if "score" in r]
    if len(scored) < 2:
        return {}
    first, last = scored[0], scored[-1]
    out: dict[str, dict[str, float]] = {}
    for key in EFFECT_KEYS:
        a, b = float(first[key]), float(last[key])
        out[key] = {"first": a, "last": b, "change": b - a}
    return out


def _summary(result: dict[str, Any]) -> str:
    lines = []
    for r in result["tasks"]:
        if "score" not in r:
            lines.append(f"task {r['task']}: no data ({r['fault']})")
            continue
        lines.append(
            f"task {r['task']}: score {r['score']:.1f}  θ_SD {r['theta_sd_deg']:.2f}°  "
            f"θ̄ {r['theta_bar_deg']:.2f}°  θ_MD {r['theta_md_deg']:.2f}°  "
            f"ω_SD {r['omega_sd_dps']:.2f}°/s" + (f"  FAULT {r['fault']}" if r["fault"] else "")
        )
    for key, v in result["first_to_last"].items():
        lines.append(f"{key}: {v['first']:.3f} → {v['last']:.3f} (change {v['change']:+.3f})")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """CLI entry point; prints JSON (``--summary`` for a table)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--tasks", type=int, default=7)
    ap.add_argument("--duration", type=float, default=70.0)
    ap.add_argument(
        "--mode",
        default="active-assisted",
        choices=["passive-driven", "active-assisted", "active-resisted"],
    )
    ap.add_argument(
        "--direction", default="left-to-right", choices=["left-to-right", "right-to-left"]
    )
    ap.add_argument("--pattern", default="bimanual", choices=["bimanual", "unilateral"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--practice", type=int, default=0)
    ap.add_argument("--summary", action="store_true", help="print a table instead of JSON")
    args = ap.parse_args(argv)
    result = run_virtual_phase(
        args.tasks,
        args.duration,
        mode=args.mode,
        direction=args.direction,
        pattern=args.pattern,
        seed=args.seed,
        practice_runs=args.practice,
    )
    if args.summary:
        print(_summary(result))
    else:
        print(json.dumps(result, indent=2, default=_json_default))
    return 0


def _json_default(value: object) -> object:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return str(value)


if __name__ == "__main__":
    sys.exit(main())
