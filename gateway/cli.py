"""``python -m gateway``: run the gateway, an experiment, or the tick benchmark.

::

    python -m gateway [--rig sim|serial:PORT] [--ws-port P] [--ws-host H] [--interactive]
                      [--duration S]            # the gateway: engine + runner + websocket
    python -m gateway experiment NAME [--json]  # one JSON object
    python -m gateway bench [--json]            # DESIGN §4 figures

Bad arguments exit with status 2 and a one-line reason (argparse convention).
Without a command the gateway runs (gateway/app.py), on ``--ws-port`` or
``DUET_GATEWAY_WS_PORT``; if stdin is a terminal, typing ``e`` + Enter is the
keyboard e-stop and ``r`` + Enter requests a reset. (The engine-only demo loop
that ran without ``--ws-port`` is gone: issue 15 item 4.)
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

__all__ = ["RigSpec", "build_parser", "experiments", "main"]

log = logging.getLogger("gateway")


@dataclass(frozen=True)
class RigSpec:
    kind: str  # "sim" | "serial"
    port: str | None = None

    def __str__(self) -> str:
        return self.kind if self.port is None else f"{self.kind}:{self.port}"


def parse_rig(text: str) -> RigSpec:
    """``sim`` or ``serial:PORT`` (argparse type: errors become exit code 2)."""
    if text == "sim":
        return RigSpec("sim")
    if text.startswith("serial:") and len(text) > len("serial:"):
        return RigSpec("serial", text[len("serial:") :])
    raise argparse.ArgumentTypeError(f"expected 'sim' or 'serial:PORT', got {text!r}")


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}")
    return value


def experiments() -> dict[str, Callable[[], dict[str, Any]]]:
    """The sim engineer's registry plus ``safety`` (ours)."""
    from gateway.experiments.safety import safety_experiment

    found: dict[str, Callable[[], dict[str, Any]]] = {}
    try:
        from gateway.experiments import EXPERIMENTS

        found.update(EXPERIMENTS)
    except ImportError:  # registry not written yet
        pass
    found.setdefault("safety", safety_experiment)
    return found


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m gateway",
        description="Duet gateway: drives the master–slave rig at 1 kHz.",
    )
    p.add_argument(
        "--rig",
        type=parse_rig,
        default=RigSpec("sim"),
        help="'sim' (built-in simulator, default) or 'serial:PORT'",
    )
    p.add_argument(
        "--duration", type=_positive_float, default=None, help="stop after S seconds (run)"
    )
    p.add_argument("--seed", type=int, default=0, help="simulator and subject seed")
    p.add_argument(
        "--no-realtime", action="store_true", help="do not try SCHED_FIFO for the tick thread"
    )
    p.add_argument("--cpu", type=int, default=None, help="pin the tick thread to this CPU")
    p.add_argument(
        "--log-level",
        choices=["debug", "info", "warning", "error"],
        default="info",
        help="logging level (default info)",
    )
    _add_serve_arguments(p)
    sub = p.add_subparsers(
        dest="command", metavar="{experiment,bench,run-protocol,flush-outbox,supervise}"
    )
    ex = sub.add_parser("experiment", help="run one scripted experiment, print one JSON object")
    ex.add_argument("name", help="experiment name (see 'python -m gateway experiment list')")
    ex.add_argument("--json", action="store_true", help="compact single-line JSON")
    b = sub.add_parser("bench", help="tick benchmark (DESIGN §4), print one JSON object")
    b.add_argument("--json", action="store_true", help="compact single-line JSON")
    b.add_argument("--ticks", type=_positive_int, default=20_000, help="un-paced ticks")
    b.add_argument(
        "--lateness-ticks",
        type=_positive_int,
        default=20_000,
        help="paced ticks per side, in alternating 1 s blocks",
    )
    from gateway import batch

    batch.add_parser(sub)
    batch.add_flush_parser(sub)
    # Listed for --help only: main() hands "supervise" its raw arguments (gateway.supervise).
    sub.add_parser(
        "supervise",
        add_help=False,
        help="run the gateway, restarting it with backoff (make run uses it)",
    )
    return p


# --- serve (websocket gateway; owned by the stream engineer, see gateway/app.py) ---
def _add_serve_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("serve (websocket gateway, gateway/app.py)")
    g.add_argument(
        "--ws-port",
        type=int,
        default=None,
        help="serve the rig at ws://HOST:PORT/ws (default DUET_GATEWAY_WS_PORT; 0: any free port)",
    )
    g.add_argument(
        "--ws-host",
        default="127.0.0.1",
        help="websocket bind address (default 127.0.0.1; development mode: loopback only)",
    )
    g.add_argument(
        "--interactive",
        action="store_true",
        help="simulator limbs driven by the browser's limb_input instead of a virtual subject",
    )
    g.add_argument(
        "--lsl",
        action="store_true",
        default=None,
        help="publish Lab Streaming Layer outlets: the rig's state at 1 kHz (MoCap) and the "
        "protocol's events (Markers); default DUET_LSL",
    )


def _keyboard(engine: Any) -> None:
    """The keyboard e-stop (SPEC §3): ``e`` + Enter latches it, ``r`` + Enter asks a reset.

    A daemon thread blocked on stdin; ``estop``/``submit`` never block the tick.
    """
    from gateway.engine import Reset

    for line in sys.stdin:
        cmd = line.strip().lower()
        if cmd in ("e", "estop", "stop"):
            engine.estop("keyboard")
        elif cmd in ("r", "reset"):
            engine.submit(Reset())


def _cmd_serve(args: argparse.Namespace) -> int:
    """``python -m gateway --ws-port PORT ...``: run until Ctrl-C / SIGTERM.

    Returns the exit status: 0 clean, 1 the tick thread crashed, 2 bad
    configuration (one line on stderr).
    """
    import asyncio

    from pydantic import ValidationError

    from gateway.app import AppOptions, ConfigError, GatewayApp
    from gateway.session.control import validation_text
    from gateway.settings import GatewaySettings
    from gateway.stream.server import BindRefused, ServerConfig

    def fail(text: str) -> int:
        print(f"python -m gateway: error: {text}", file=sys.stderr)
        return 2

    try:
        settings = GatewaySettings()
    except ValidationError as exc:
        return fail(f"bad DUET_* setting: {validation_text(exc)}")
    port = args.ws_port if args.ws_port is not None else settings.gateway_ws_port
    options = AppOptions(
        rig=str(args.rig),
        host=args.ws_host,
        port=port,
        interactive=args.interactive,
        seed=args.seed,
        realtime=not args.no_realtime,
        cpu=args.cpu,
        server=ServerConfig(limits=settings.stream_limits),
        lsl=args.lsl,
    )
    try:
        app = GatewayApp(settings, options)
    except (ConfigError, BindRefused) as exc:
        return fail(str(exc))
    if sys.stdin is not None and sys.stdin.isatty():
        threading.Thread(target=_keyboard, args=(app.engine,), daemon=True, name="keyboard").start()
    try:
        return asyncio.run(app.run_until_signal(args.duration))
    except ConfigError as exc:
        return fail(str(exc))
    except OSError as exc:  # e.g. the port is taken
        return fail(f"cannot listen on {options.host}:{port}: {exc.strerror or exc}")


def _dump(obj: dict[str, Any], compact: bool) -> str:
    if compact:
        return json.dumps(obj, ensure_ascii=False, separators=(",", ":"), default=str)
    return json.dumps(obj, ensure_ascii=False, indent=2, default=str)


def _cmd_experiment(p: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    registry = experiments()
    if args.name == "list":
        print(_dump({"experiments": sorted(registry)}, args.json))
        return 0
    fn = registry.get(args.name)
    if fn is None:
        p.error(f"unknown experiment {args.name!r}; available: {', '.join(sorted(registry))}")
    print(_dump(fn(), args.json))
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from gateway.loop.bench import run_bench

    result = run_bench(
        ticks=args.ticks, lateness_ticks=args.lateness_ticks, realtime=not args.no_realtime
    )
    print(_dump(result, args.json))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    raw = list(sys.argv[1:] if argv is None else argv)
    if raw[:1] == ["supervise"]:
        # Everything after "supervise" belongs to it (and, after "--", to the child gateway).
        from gateway import supervise

        return supervise.main(raw[1:])
    parser = build_parser()
    args = parser.parse_args(raw)
    logging.basicConfig(
        level=getattr(logging, args.log_level.upper()),
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    # httpx logs every request at INFO: one line per heartbeat. The heartbeat's
    # own DEBUG line (gateway.session.sync) replaces it; failures still warn there.
    logging.getLogger("httpx").setLevel(max(logging.WARNING, logging.root.level))
    if args.command == "experiment":
        return _cmd_experiment(parser, args)
    if args.command == "bench":
        return _cmd_bench(args)
    if args.command in ("run-protocol", "flush-outbox"):
        return int(args.func(args))
    return _cmd_serve(args)
