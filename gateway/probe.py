"""``python -m gateway.probe PATH``: run the 1 kHz loop against a serial rig.

A small stand-alone gateway — :class:`~gateway.rig.serial.driver.SerialRig` +
:class:`~gateway.engine.TickEngine` in ``DEVICE_CLOCKED`` mode, no websocket,
no session — for checking a rig link on the bench and for the fault-injection
tests, which stall it with SIGSTOP. It prints JSON lines on stdout: ``ready``
once the rig is configured and active, ``fault`` when the supervisor latches,
``report`` at the end (counters, loop statistics, and whether any output was
applied after the fault). Exit code 2 for a startup error (bad port, no
handshake), like ``python -m gateway``.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import threading
import time
from collections.abc import Sequence
from types import FrameType
from typing import Any

from gateway.compose import ConfigError, build_engine, build_serial
from gateway.control.safety import SafetyLimits
from gateway.engine import DriveMode
from gateway.loop.ring import FLAG_BRIDGE, FLAG_RELAY, TickRing
from gateway.rig.serial.driver import SerialRig, SerialRigConfig, SerialRigError

__all__ = ["build_parser", "main", "outputs_after_fault"]


def outputs_after_fault(ring: TickRing) -> int:
    """Rows of ``ring`` where a fault was latched yet relay or bridge was applied."""
    chunk = ring.read_since(0)
    if not len(chunk):
        return 0
    fault = chunk.columns["fault_code"]
    flags = chunk.columns["flags"]
    return int(((fault != 0) & ((flags & (FLAG_RELAY | FLAG_BRIDGE)) != 0)).sum())


def _emit(event: dict[str, Any]) -> None:
    sys.stdout.write(json.dumps(event, default=str) + "\n")
    sys.stdout.flush()


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m gateway.probe", description=__doc__)
    p.add_argument("port")
    p.add_argument("--seconds", type=float, default=2.0, help="run this long (0: until SIGTERM)")
    p.add_argument("--drive", choices=[m.value for m in DriveMode], default="free")
    p.add_argument("--comms-timeout-ms", type=float, default=3.0)
    p.add_argument("--watchdog-ms", type=int, default=5, help="firmware watchdog sent in LIMITS")
    p.add_argument("--no-realtime", action="store_true", help="do not ask for SCHED_FIFO")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)

    limits = SafetyLimits(comms_timeout_s=args.comms_timeout_ms * 1e-3)
    cfg = SerialRigConfig(watchdog_s=args.watchdog_ms * 1e-3)
    try:
        rig = build_serial(args.port, limits, cfg).rig
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    assert isinstance(rig, SerialRig)
    engine = build_engine(rig, limits=limits, drive_mode=DriveMode(args.drive))
    try:
        engine.open()
    except SerialRigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        rig.finalize()
        return 2
    stop = threading.Event()

    def _stop(signum: int, frame: FrameType | None) -> None:
        stop.set()

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    engine.start(realtime=not args.no_realtime)
    _emit({"event": "ready", "firmware": rig.firmware.firmware_id if rig.firmware else None})
    end = math.inf if args.seconds <= 0 else time.monotonic() + args.seconds
    reported = False
    while not stop.is_set() and time.monotonic() < end and engine.running:
        stop.wait(0.01)
        fault = engine.fault
        if fault is not None and not reported:
            reported = True
            _emit({"event": "fault", "code": fault.code.label, "reason": fault.reason,
                   "detail": fault.detail})  # fmt: skip
    engine.stop()
    fault = engine.fault
    report = {
        "event": "report",
        "fault": None if fault is None else fault.code.label,
        "reason": None if fault is None else fault.reason,
        "detail": None if fault is None else fault.detail,
        "ticks": engine.ticks,
        "outputs_after_fault": outputs_after_fault(engine.ring),
        "counters": rig.link_counters(),
        "loop": engine.stats.to_dict(),
        "crash": None if engine.crash is None else repr(engine.crash),
        "realtime": None if engine.realtime is None else engine.realtime.message,
    }
    engine.close()
    _emit(report)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
