"""Lab Streaming Layer cost on the tick (issue 17 item 1): prints one JSON object.

One run, alternating blocks of ``--block-ticks`` paced (self-clocked, 1 kHz)
ticks of the full simulated chain (simulator + virtual subject running a task +
estimator + controller + supervisor + ring publish), with the LSL publisher
(gateway.lsl, its own thread, pushing every 10 ms to a pylsl inlet in a child
process) pushing and paused, so both sides see the same machine noise:

* ``tick_cpu_p99_us`` off/on and ``tick_cpu_p99_increase`` — per-tick CPU time
  (``time.thread_time_ns`` around each tick). Goal: increase ≤ 5 %.
* ``lateness_p99_us`` off/on and ``lateness_ratio`` (on / off). Goal ≤ 1.2.

Run it inside an isolated network namespace with discovery kept on the machine
(docs/interoperability.md "Lab Streaming Layer")::

    LSLAPICFG=tests/gateway/lsl_api.cfg unshare -n sh -c \\
        'ip link set lo up && exec .venv/bin/python bench/bench_lsl.py'
"""

from __future__ import annotations

import argparse
import gc
import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gateway.loop.bench import SimSetup
from gateway.loop.clock import WallClock
from gateway.loop.scheduler import LoopMode, OverrunStats, Scheduler
from gateway.lsl import LslPublisher, source_id

RIG = "bench-rig"
_INLET = f"""
import pylsl, sys
found = pylsl.resolve_byprop("source_id", {source_id(RIG, "mocap")!r}, timeout=30)
inlet = pylsl.StreamInlet(found[0]); inlet.open_stream(timeout=10)
print("open", flush=True)
n = 0
while True:
    data, _ = inlet.pull_chunk(timeout=1.0, max_samples=4096)
    n += len(data)
"""


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--blocks", type=int, default=20, help="blocks per side")
    ap.add_argument("--block-ticks", type=int, default=1000)
    args = ap.parse_args()

    setup = SimSetup(mode=LoopMode.SELF_CLOCKED, clock=WallClock())
    eng = setup.engine
    lsl = LslPublisher(eng.ring, eng.dt_s, rig_name=RIG)
    eng.run(max_ticks=10)  # a first row: the publisher makes its outlets from it
    lsl.start()
    if not lsl.ready.wait(30):
        raise SystemExit(f"LSL did not start: {lsl.error}")
    inlet = subprocess.Popen([sys.executable, "-c", _INLET], stdout=subprocess.PIPE, text=True)
    assert inlet.stdout is not None
    inlet.stdout.readline()  # "open": the inlet is connected
    gc.collect()
    eng.freeze_heap()

    n = args.blocks * args.block_ticks
    cpu = {"off": np.empty(n, dtype=np.int64), "on": np.empty(n, dtype=np.int64)}
    stats = {"off": OverrunStats(), "on": OverrunStats()}
    filled = {"off": 0, "on": 0}
    tt = time.thread_time_ns

    def blocks() -> None:
        for _ in range(args.blocks):
            for side in ("off", "on"):
                lsl.paused = side == "off"
                out, i0 = cpu[side], filled[side]
                k = [i0]

                def tick(lateness_s: float, out: np.ndarray = out, k: list[int] = k) -> None:
                    a = tt()
                    eng.tick(lateness_s)
                    out[k[0]] = tt() - a
                    k[0] += 1

                Scheduler(eng.dt_s, LoopMode.SELF_CLOCKED, WallClock(), stats[side]).run(
                    tick, max_ticks=args.block_ticks
                )
                filled[side] = k[0]

    assert lsl._thread is not None and lsl._thread.native_id is not None
    schedstat = Path(f"/proc/self/task/{lsl._thread.native_id}/schedstat")
    cpu0, wall0 = int(schedstat.read_text().split()[0]), time.perf_counter()
    pushed0 = lsl.samples_pushed
    worker = threading.Thread(target=blocks, name="bench-lsl")
    worker.start()
    worker.join()
    lsl_cpu_ns = int(schedstat.read_text().split()[0]) - cpu0
    wall = time.perf_counter() - wall0
    pushed = lsl.samples_pushed - pushed0
    lsl.close()
    inlet.kill()
    inlet.wait()
    delays = np.asarray(lsl.push_delays_s) * 1e3
    rows = eng.ring.read_since(max(0, eng.ring.count - 20_000)).columns
    p99 = {s: float(np.percentile(cpu[s][: filled[s]], 99)) * 1e-3 for s in cpu}
    late = {s: stats[s].percentile_s(99) * 1e6 for s in stats}
    print(
        json.dumps(
            {
                "ticks_per_side": n,
                "tick_cpu_p99_us": {s: round(v, 2) for s, v in p99.items()},
                "tick_cpu_p99_increase": round(p99["on"] / p99["off"] - 1.0, 4),
                "lateness_p99_us": {s: round(v, 1) for s, v in late.items()},
                "lateness_ratio": round(late["on"] / max(late["off"], 1e-9), 3),
                "samples_pushed": pushed,
                # the publisher thread's own CPU (it runs beside the tick, never in it)
                "lsl_thread_cpu_ms_per_s": round(lsl_cpu_ns * 1e-6 / wall, 3),
                "lsl_thread_cpu_us_per_sample": round(lsl_cpu_ns * 1e-3 / max(pushed, 1), 3),
                # stamp = the tick's read time: after its release by its lateness
                "stamp_after_release_p50_p99_us": [
                    round(float(np.percentile(rows["lateness_s"], q)) * 1e6, 1) for q in (50, 99)
                ],
                # what a push-time stamp would be late by (oldest row of each chunk)
                "push_delay_p50_p99_ms": [
                    round(float(np.percentile(delays, q)), 2) for q in (50, 99)
                ],
                "clock_offset_us": round(lsl.clock_offset_s * 1e6, 3),
                "clock_offset_uncertainty_us": round(lsl.clock_offset_uncertainty_s * 1e6, 3),
                "goals": {"tick_cpu_p99_increase_max": 0.05, "lateness_ratio_max": 1.2},
            }
        )
    )


if __name__ == "__main__":
    main()
