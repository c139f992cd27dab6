"""``python -m gateway.emulator --pty [options]``: a rig firmware on a pseudo-terminal.

The FIRST stdout line is the port path for the gateway
(``python -m gateway --rig serial:PATH``); every later line is a JSON event.
See docs/serial-protocol.md ("Driver and emulator") for the flags.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from collections.abc import Sequence
from types import FrameType

from gateway.emulator.faults import FaultInjector
from gateway.emulator.firmware import Firmware
from gateway.emulator.shell import Emulator, PeriodicFault, PtyPort
from gateway.rig.base import COUNTS_PER_MOTOR_REV
from gateway.rig.serial.codec import PROTOCOL_VERSION
from gateway.rig.sim.params import RigParams
from gateway.rig.sim.rig import LimbTorqueSource, SimRig

__all__ = ["build_parser", "main"]


def _gear_ratios(text: str) -> tuple[float, float]:
    try:
        a, b = (float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected N1,N2 (e.g. 66,66), got {text!r}") from None
    if a <= 0 or b <= 0:
        raise argparse.ArgumentTypeError("gear ratios must be > 0")
    return a, b


def _angle_range(text: str) -> tuple[float, float]:
    try:
        a, b = (float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected MIN,MAX in degrees, got {text!r}") from None
    if not (math.isfinite(a) and math.isfinite(b) and a < b):
        raise argparse.ArgumentTypeError("MIN must be below MAX (finite degrees)")
    return a, b


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m gateway.emulator",
        description="Duet rig firmware emulator on a pseudo-terminal (1 kHz, simulator physics).",
    )
    p.add_argument("--pty", action="store_true", required=True, help="serve on a new pty pair")
    p.add_argument("--link", metavar="PATH", help="keep a symlink PATH → the pty slave")
    p.add_argument("--seed", type=int, default=0, help="seed of physics noise and injected faults")
    p.add_argument("--gear-ratios", type=_gear_ratios, default=(66.0, 66.0), metavar="N1,N2")
    p.add_argument("--torque-channels", action="store_true", help="fit torque transducers")
    p.add_argument(
        "--subject",
        action="store_true",
        help="forearms on the handles, held by a virtual subject (default: no forearms)",
    )
    p.add_argument("--firmware-id", default="duet-emu 1.0.0")
    p.add_argument(
        "--hard-limits-deg",
        type=_angle_range,
        default=None,
        metavar="MIN,MAX",
        help="the firmware's own hard position limits, handle degrees, both sides: reported "
        "in HARD_LIMITS at the handshake and enforced on LIMITS (default: none)",
    )
    p.add_argument(
        "--protocol-version", type=int, default=PROTOCOL_VERSION, help="to test a mismatch"
    )
    p.add_argument(
        "--control",
        choices=("none", "stdin"),
        default="none",
        help="stdin: read control commands from stdin (and exit at EOF)",
    )
    p.add_argument("--max-seconds", type=float, default=None, help="exit after this long")
    p.add_argument(
        "--realtime",
        action=argparse.BooleanOptionalAction,
        default=True,
        help=(
            "run the 1 kHz loop under SCHED_FIFO if the process may (default: on; "
            "--no-realtime: time-shared, so host CPU load pauses the stream)"
        ),
    )
    g = p.add_argument_group("fault injection (periods in firmware ms)")
    g.add_argument("--garbage-every-ms", type=int, metavar="MS")
    g.add_argument("--garbage-bytes", type=int, default=32, metavar="N")
    g.add_argument("--flip-every-ms", type=int, metavar="MS")
    g.add_argument("--drop-every-ms", type=int, metavar="MS")
    g.add_argument("--unplug-after-ms", type=int, metavar="MS")
    g.add_argument("--replug-after-ms", type=int, metavar="MS", help="after each unplug")
    return p


def _make_firmware(args: argparse.Namespace) -> Firmware:
    n1, n2 = args.gear_ratios
    params = RigParams(
        gear_ratio_1=n1, gear_ratio_2=n2, torque_channels=args.torque_channels, seed=args.seed
    )
    limb: LimbTorqueSource | None = None
    if args.subject:
        from gateway.rig.sim.subject import VirtualSubject, gravity_from_params

        limb = VirtualSubject(gravity_torque=gravity_from_params(params))
    else:
        # Nobody on the rig: no forearm mass on the handles, so they rest
        # where they are (handle gravity is not modelled, SPEC §1.1).
        params = params.without_limbs()
    rig = SimRig(params, limb)
    hard: tuple[int, int, int, int] | None = None
    if args.hard_limits_deg is not None:
        lo, hi = (math.radians(a) for a in args.hard_limits_deg)
        k1, k2 = (COUNTS_PER_MOTOR_REV * n / (2 * math.pi) for n in (n1, n2))
        # rounded inwards: the firmware's stops are where it says, not a count beyond
        hard = (math.ceil(lo * k1), math.floor(hi * k1), math.ceil(lo * k2), math.floor(hi * k2))
    return Firmware(
        rig,
        firmware_id=args.firmware_id,
        protocol_version=args.protocol_version,
        hard_limits_counts=hard,
    )


def _go_realtime(emu: Emulator) -> None:
    """Put the 1 kHz loop (this thread) under SCHED_FIFO, if the process may.

    The emulator stands in for an MCU whose clock nothing on the host can
    delay. Time-shared, it is not one: while the gateway starts up (its main
    thread busy, its tick thread under SCHED_FIFO) or anything else loads the
    CPUs, it waits on the run queue for 4-30 ms, its SENSOR stream really
    stops, and the gateway rightly latches comms loss. Call this after the
    control thread has started, so only the loop thread is real-time.
    """
    from gateway.loop.rt import try_realtime

    status = try_realtime()
    emu.emit({"event": "realtime", "fifo": status.fifo, "message": status.message})
    if not status.fifo:
        print(
            "gateway.emulator: no SCHED_FIFO for the 1 kHz loop; under CPU load the "
            "stream can pause for > 3 ms, which the gateway reports as comms loss",
            file=sys.stderr,
            flush=True,
        )


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    fw = _make_firmware(args)
    inj = FaultInjector(args.seed)
    port = PtyPort(args.link)
    emu = Emulator(fw, port, inj)
    if args.garbage_every_ms:
        emu.periodic.append(
            PeriodicFault(args.garbage_every_ms, lambda: inj.garbage(args.garbage_bytes))
        )
    if args.flip_every_ms:
        emu.periodic.append(PeriodicFault(args.flip_every_ms, lambda: inj.flip(1)))
    if args.drop_every_ms:
        emu.periodic.append(PeriodicFault(args.drop_every_ms, lambda: inj.drop(1)))
    emu.unplug_at = args.unplug_after_ms
    emu.replug_after = args.replug_after_ms

    def _stop(signum: int, frame: FrameType | None) -> None:
        emu.stop.set()

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    path = port.open()
    print(path, flush=True)  # FIRST line: the path the gateway opens
    if args.control == "stdin":
        emu.start_control_thread(sys.stdin)
    if args.realtime:
        _go_realtime(emu)
    max_ticks = None if args.max_seconds is None else round(args.max_seconds * 1000)
    t0 = time.monotonic()
    try:
        emu.run(max_ticks=max_ticks)
    finally:
        emu.emit({**emu.status(), "event": "exit", "ran_s": round(time.monotonic() - t0, 3)})
        port.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
