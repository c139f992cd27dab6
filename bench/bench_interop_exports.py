"""BIDS-Motion and C3D export of a 7-task session (issue 17): prints ONE JSON object.

Seven task recordings of ``--task-s`` seconds at 1 kHz (20 s by default: the
quick-demo protocol's tasks, the sessions `make run` seeds; ``--task-s 60`` for
longer tasks), made as a rig makes them (Parquet, the
recording contract), exported in one process exactly as the endpoints do
(``export_bids.bids_entries`` / ``export_c3d.task_c3d`` through
``exports.stream_zip``: parse each recording, convert, write, deflate), the
whole ZIP drained. No database or HTTP: the planning query is small next to
the per-sample work timed here.

Goal: ≤ 2 s each. Wall-clock on a shared 2-core VM (other work running): read
the median of ``--rounds``.

    .venv/bin/python bench/bench_interop_exports.py [--rounds 3] [--task-s 20]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
import uuid
from datetime import UTC, datetime
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from backend.recordings.parquet import parse_recording  # noqa: E402
from backend.services.export_bids import BidsPlan, BidsSession, BidsTask, bids_entries  # noqa: E402
from backend.services.export_c3d import task_c3d  # noqa: E402
from backend.services.exports import stream_zip  # noqa: E402
from tests.backend.recordings import make_task_body  # noqa: E402
from training.schemas import TaskParameters  # noqa: E402

TASKS = 7


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--task-s", type=float, default=20.0)
    args = parser.parse_args()
    params = TaskParameters(
        speed_dps=8, peaks_deg=[20, 30], duration_s=args.task_s, band_width_deg=4
    )
    session_id = str(uuid.uuid4())
    bodies: dict[str, bytes] = {}
    tasks = []
    for i in range(TASKS):
        task_id, body = make_task_body(session_id, task_index=i, params=params, torques=True)
        bodies[task_id] = body
        tasks.append(
            BidsTask(
                task_id,
                f"p0task{i}",
                1,
                "task",
                "completed",
                datetime.now(UTC),
                "active-assisted",
                "left-to-right",
                "bimanual",
                params.model_dump(mode="json"),
            )
        )
    plan = BidsPlan(
        "S-BENCH",
        "SBENCH",
        [BidsSession("01", session_id, "bench", datetime.now(UTC), tasks)],
        "bench session",
    )
    samples = sum(parse_recording(b).n_samples for b in bodies.values())

    def bids() -> int:
        return sum(len(c) for c in stream_zip(bids_entries(plan, bodies.get)))

    def c3d() -> int:
        entries = ((f"{t}.c3d", task_c3d(parse_recording(b), "S-BENCH")) for t, b in bodies.items())
        return sum(len(c) for c in stream_zip(entries))

    times: dict[str, list[float]] = {"bids": [], "c3d": []}
    sizes: dict[str, int] = {}
    for _ in range(args.rounds):
        for name, run in (("bids", bids), ("c3d", c3d)):
            start = time.perf_counter()
            sizes[name] = run()
            times[name].append(time.perf_counter() - start)
    print(
        json.dumps(
            {
                "bench": "interop_exports",
                "tasks": TASKS,
                "task_s": args.task_s,
                "samples": samples,
                "rounds": args.rounds,
                "load_average_1min": os.getloadavg()[0],
                "cpus": os.cpu_count(),
                **{
                    f"{name}_s": {
                        "median": statistics.median(v),
                        "max": max(v),
                        "all": [round(x, 3) for x in v],
                    }
                    for name, v in times.items()
                },
                **{f"{name}_zip_bytes": size for name, size in sizes.items()},
                "goal_s": 2.0,
                "within_goal": all(statistics.median(v) <= 2.0 for v in times.values()),
            }
        )
    )


if __name__ == "__main__":
    main()
