"""Serial link against the pty emulator: host CPU per tick and frame timing. One JSON object.

Runs ``python -m gateway.emulator --pty`` as a subprocess and the gateway's
``SerialRig`` in this process, device-clocked (read → write, one command per
frame), and reports:

* host CPU time of ``read()`` + ``write()`` per tick (thread CPU time, so
  time spent blocked waiting for the next frame is not counted);
* intervals between frames as the host sees them (p50/p99/max) and how many
  exceed the 3 ms comms limit and the 5 ms watchdog — a measure of the VM,
  which is why the defaults are for real rigs and the tests use generous
  limits;
* the emulator's own overruns and the late commands both sides counted.

    .venv/bin/python bench/bench_serial.py [--seconds S] [--realtime]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np

from gateway.control.safety import SafetyLimits
from gateway.emulator.process import EmulatorProcess
from gateway.rig.base import SAFE_COMMAND
from gateway.rig.serial.driver import SerialRig, SerialRigConfig


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--realtime", action="store_true", help="SCHED_FIFO for both sides")
    args = ap.parse_args()
    limits = SafetyLimits(comms_timeout_s=0.2)
    with EmulatorProcess(["--seed", "0"], realtime=args.realtime) as emu:
        rig = SerialRig(emu.path, limits, SerialRigConfig(watchdog_s=0.1))
        rig.configure()
        rig.activate()
        if args.realtime:
            from gateway.loop.rt import try_realtime

            try_realtime()
        n_max = int(args.seconds * 1000) + 10
        arrive = np.empty(n_max)
        cpu = np.empty(n_max)
        n = 0
        end = time.perf_counter() + args.seconds
        while n < n_max and time.perf_counter() < end:
            c0 = time.thread_time()
            rig.read()
            t = time.perf_counter()
            c1 = time.thread_time()
            rig.write(SAFE_COMMAND)
            cpu[n] = (time.thread_time() - c1) + (c1 - c0)
            arrive[n] = t
            n += 1
        st = emu.status()
        counters = rig.link_counters()
        rig.finalize()
    d_ms = np.diff(arrive[:n]) * 1e3
    out = {
        "bench": "serial",
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
        "realtime": args.realtime,
        "seconds": args.seconds,
        "ticks": n,
        "host_cpu_per_tick_us_p50": float(np.percentile(cpu[:n], 50) * 1e6),
        "host_cpu_per_tick_us_p99": float(np.percentile(cpu[:n], 99) * 1e6),
        "frame_interval_ms_p50": float(np.percentile(d_ms, 50)),
        "frame_interval_ms_p99": float(np.percentile(d_ms, 99)),
        "frame_interval_ms_max": float(d_ms.max()),
        "gaps_over_3ms_per_s": float((d_ms > 3.0).sum() / args.seconds),
        "gaps_over_5ms_per_s": float((d_ms > 5.0).sum() / args.seconds),
        "emulator_overruns": st["overruns"],
        "late_commands_host": counters["late_commands"],
        "late_commands_firmware": st["late_commands"],
        "skipped_frames": counters["skipped_frames"],
        "stale_reads": counters["stale_reads"],
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
