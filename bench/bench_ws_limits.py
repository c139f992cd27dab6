"""Websocket limits vs the 1 kHz loop (issue 14 item 9). Prints ONE JSON object; not a test.

Runs a real GatewayApp (interactive simulator, self-clocked at 1 kHz,
realtime requested, websocket server in its own process as deployed) in this
process and the browsers in a *separate* process, and compares, in windows
that alternate within one run (this VM's noise drifts over tens of seconds,
so conditions measured a minute apart would compare the drift):

* ``bare``: no client connected;
* ``viewers``: the 20 viewers alone (what the flooder adds is the rest);
* ``at_limit``: 20 viewers reading the stream plus one client sending valid
  ``limb_input`` at its rate limit (the burst, then 97 % of the sustained
  rate: everything it sends is carried out);
* ``flood``: 20 viewers plus one client sending valid ``limb_input`` as fast
  as it can; the limiter drops what is over the limit and closes it (4429),
  and it reconnects at once and floods again, as an attacker would.

Then the same gateway with the limits off (``--no-old`` skips it): ``bare``
against ``flood``, which is the behaviour before the limits (no caps, no
rate, no ``limb_input`` coalescing: every message reaches the gateway
process, one round trip each).

For each condition: tick lateness p50/p99 (µs) and the ratio loaded/bare
(goal: p99 ratio ≤ 1.2 for ``at_limit`` and ``flood``), overrun fraction
(ticks that started a whole period late), loop rate (ticks per second of
wall time), and the messages the flooder sent and the gateway carried out
per second.

    .venv/bin/python bench/bench_ws_limits.py [--cycles 4] [--window 3] [--viewers 20] [--no-old]
                                              [--modes viewers,at_limit,flood] [--rate R --burst B]

``BENCH_WS_MESSAGE=ping`` floods ``ping`` instead (the message a client can send
at full rate on a real rig; answered by the websocket process, so it never
reaches the gateway process, in either gateway).

Figures of 2026-12-18 (2 shared cores, 6 cycles of 4 s, p99 ratio loaded/bare):
viewers ≈ 0.9–1.5 (noise), ``at_limit`` limb_input 2.4–2.7 (≈ 50 carried out
per second after coalescing; mean ratio 1.4), ``flood`` 1.0–1.1 (closed 4429,
address refused 10 s), limits off ``flood`` 3.8 (1660 carried out per second,
the gateway's event loop at 26 % CPU). The ≤ 1.2 goal is met for a flood, not
for a client at the limit: 50 ``limb_input`` a second through the gateway
process (the browser's own rate) cost the tick that much.

``--limb-path`` picks how ``limb_input`` reaches the tick: ``slot`` (deployed:
the websocket process writes it to shared memory, gateway/stream/limbslot.py),
``ipc`` (through the gateway process, as before), ``both`` (one gateway after
the other; the IPC run is ``limited_ipc``). ``carried_out_per_s`` counts both
ways; ``gateway_process_commands_per_s`` and ``limb_slot_writes_per_s`` split it.

Figures of 2026-12-18 01:10–01:17 UTC with ``--limb-path both --no-old``
(p99 ratio loaded/bare; machine shared with other test runs):
4 cycles × 3 s: slot: bare p99 68 µs, viewers 1.24, ``at_limit`` 1.07 (mean
1.01; 52 a second carried out, 0 through the gateway process), ``flood`` 1.36;
ipc: bare p99 104 µs, viewers 1.19, ``at_limit`` 1.94, ``flood`` 0.97.
6 cycles × 4 s: slot: bare 73 µs, viewers 1.33, ``at_limit`` 1.28 (mean
1.43), ``flood`` 1.22; ipc: bare 86 µs, viewers 1.19, ``at_limit`` 2.68 (mean
2.45), ``flood`` 1.19. Again 4 × 3 s (memoryview slot, 01:25): slot: bare
101 µs, viewers 1.33, ``at_limit`` 1.27 (mean 1.06), ``flood`` 1.10; ipc:
bare 84 µs, viewers 1.28, ``at_limit`` 2.31 (mean 1.28), ``flood`` 0.86.
Through the slot a client at its limit costs the tick
no more than the viewers alone (the rest is this VM's noise); the gateway's
event loop stays at its bare ≈ 18 ms of CPU a second (32–42 through IPC).

Figures of 2026-12-18 03:25–03:30 UTC on a quiet machine (nothing else
running), ``--limb-path slot --no-old --cycles 6 --window 3``, three runs
(p99 ratio loaded/bare): bare p99 132 / 139 / 115 µs; viewers 1.15 / 0.96 /
1.08; ``at_limit`` 0.97 / 1.03 / 1.01 (53 ``limb_input`` a second carried
out through the slot, 0 through the gateway process, overruns ≤ 0.011 %);
``flood`` 0.85 / 0.84 / 1.14 (each flooder closed 4429). The goal ≤ 1.2 holds
in every run for both loaded conditions; the earlier 1.27–1.36 were measured
while test runs shared the cores.

The client process competes for the same 2 shared cores: read ratios, not
absolute figures.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import platform
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

GOAL_LATENESS_RATIO = 1.2
LIMB_INPUT = json.dumps({"type": "limb_input", "velocity_dps": 0.0})
if os.environ.get("BENCH_WS_MESSAGE") == "ping":
    LIMB_INPUT = json.dumps({"type": "ping", "id": 1})


# ============================================================ client process
def _viewer_addr(i: int) -> tuple[str, int]:
    """Eight viewers per loopback address (the per-address cap), as on a LAN."""
    return (f"127.0.0.{2 + i // 8}", 0)


async def _window(
    port: int, viewers: int, mode: str, window_s: float, rate_per_s: float, burst: int
) -> dict[str, Any]:
    from websockets.asyncio.client import connect
    from websockets.exceptions import ConnectionClosed, InvalidStatus

    url = f"ws://127.0.0.1:{port}/ws"
    stop = asyncio.Event()
    measuring = asyncio.Event()
    stats: dict[str, Any] = {
        "viewer_batches": 0,
        "sent": 0,
        "connections": 0,
        "closed_4429": 0,
        "refused": 0,
    }

    async def viewer(i: int) -> None:
        async with connect(url, max_size=None, local_addr=_viewer_addr(i)) as ws:
            with contextlib.suppress(ConnectionClosed):
                while not stop.is_set():
                    try:
                        raw = await asyncio.wait_for(ws.recv(), timeout=0.2)
                    except TimeoutError:
                        continue
                    if '"samples"' in raw[:20] and measuring.is_set():
                        stats["viewer_batches"] += 1

    async def paced(ws: Any) -> None:
        # The burst at once, then the sustained rate (3 % under it, so that the
        # sender's own timer jitter never pushes a message over: all are carried out).
        for _ in range(burst):
            await ws.send(LIMB_INPUT)
            stats["sent"] += 1
        period = 1.0 / (rate_per_s * 0.97)
        next_t = time.perf_counter()
        while not stop.is_set():
            next_t += period
            await asyncio.sleep(max(0.0, next_t - time.perf_counter()))
            await ws.send(LIMB_INPUT)
            stats["sent"] += 1

    async def flat_out(ws: Any) -> None:
        while not stop.is_set():
            for _ in range(64):
                await ws.send(LIMB_INPUT)
            stats["sent"] += 64
            await asyncio.sleep(0)  # let the reader see a close

    async def drain(ws: Any) -> None:
        with contextlib.suppress(ConnectionClosed):
            async for _ in ws:
                pass

    async def flooder() -> None:
        while not stop.is_set():
            try:
                ws = await connect(url, local_addr=("127.0.0.250", 0))
            except InvalidStatus:
                stats["refused"] += 1
                await asyncio.sleep(0.05)
                continue
            stats["connections"] += 1
            reader = asyncio.create_task(drain(ws))
            try:
                await (paced(ws) if mode == "at_limit" else flat_out(ws))
            except ConnectionClosed:
                pass
            finally:
                if ws.close_code == 4429:
                    stats["closed_4429"] += 1
                await ws.close()
                reader.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await reader

    tasks = [asyncio.create_task(viewer(i)) for i in range(viewers)]
    await asyncio.sleep(0.5)  # viewers connected (the gateway waits for them too)
    print("ready", flush=True)
    t0 = time.perf_counter()
    measuring.set()
    flood = asyncio.create_task(flooder()) if mode != "viewers" else None
    await asyncio.sleep(window_s)
    stop.set()
    stats["span_s"] = time.perf_counter() - t0
    print("stop", flush=True)  # the window is over; tearing down is not measured
    if flood is not None:
        tasks.append(flood)
    await asyncio.gather(*tasks, return_exceptions=True)
    return stats


def client_main(port: int, viewers: int) -> None:
    """One window per ``go MODE WINDOW RATE BURST`` line; prints ``ready``, then the stats."""
    for line in sys.stdin:
        parts = line.split()
        if not parts or parts[0] != "go":
            break
        mode, window_s, rate, burst = parts[1], float(parts[2]), float(parts[3]), int(parts[4])
        stats = asyncio.run(_window(port, viewers, mode, window_s, rate, burst))
        print("done " + json.dumps(stats), flush=True)


# =========================================================== gateway process
async def _until(cond: Any, timeout_s: float = 30.0) -> None:
    async with asyncio.timeout(timeout_s):
        while not cond():
            await asyncio.sleep(0.02)


async def _run_gateway(
    args: argparse.Namespace, limited: bool, limb_slot: bool = True
) -> dict[str, Any]:
    from gateway.app import AppOptions, GatewayApp
    from gateway.loop.scheduler import LoopMode
    from gateway.settings import GatewaySettings
    from gateway.stream.limits import StreamLimits
    from gateway.stream.server import ServerConfig

    base = StreamLimits()
    if args.rate is not None or args.burst is not None:
        base = replace(
            base,
            message_rate_per_s=args.rate or base.message_rate_per_s,
            message_burst=args.burst or base.message_burst,
        )
    if args.overflow_close is not None:  # experiments: never close the paced sender
        base = replace(base, overflow_close=args.overflow_close)
    limits = (
        base
        if limited
        else replace(
            base,
            max_connections=0,
            max_connections_per_address=0,
            message_rate_per_s=0.0,
            control_rate_per_s=0.0,
            limb_input_spacing_s=0.0,
        )
    )
    settings = GatewaySettings.standalone(Path(tempfile.mkdtemp(prefix="bench-ws-limits-")))
    app = GatewayApp(
        settings,
        AppOptions(
            port=0,
            loop_mode=LoopMode.SELF_CLOCKED,
            realtime=True,
            interactive=True,
            server=ServerConfig(limits=limits),
            limb_slot=limb_slot,
        ),
    )
    carried = {"n": 0}
    inner = app.server._on_command

    async def counting(client: Any, msg: Any) -> Any:
        carried["n"] += 1
        return await inner(client, msg)

    app.server._on_command = counting  # type: ignore[assignment]

    def slot_count() -> int:
        return app.limb_slot.read_count() if app.limb_slot is not None else 0

    await app.start()
    eng = app.engine
    stats = eng.stats
    modes = tuple(args.modes.split(",")) if limited else ("flood",)
    acc: dict[str, dict[str, Any]] = {
        m: {
            "lat": [],
            "ticks": 0,
            "overruns": 0,
            "time": 0.0,
            "cpu": 0.0,
            "sent": 0,
            "carried": 0,
            "slot": 0,
            "closed_4429": 0,
            "connections": 0,
            "refused": 0,
            "viewer_batches": 0,
        }
        for m in ("bare", *modes)
    }
    proc = await asyncio.create_subprocess_exec(
        sys.executable,
        __file__,
        "--client-mode",
        "--port",
        str(app.port),
        "--viewers",
        str(args.viewers),
        cwd=str(ROOT),
        stdin=asyncio.subprocess.PIPE,
        stdout=asyncio.subprocess.PIPE,
    )
    assert proc.stdin is not None and proc.stdout is not None
    try:
        await asyncio.sleep(args.warmup)

        def begin() -> tuple[float, int, int, int, float, int]:
            return (
                time.perf_counter(),
                stats.ticks,
                stats.overruns,
                carried["n"],
                time.thread_time(),
                slot_count(),
            )

        def end(mode: str, mark: tuple[float, int, int, int, float, int]) -> None:
            t0, k0, o0, c0, cpu0, s0 = mark
            a = acc[mode]
            a["time"] += time.perf_counter() - t0
            a["cpu"] += time.thread_time() - cpu0
            n = stats.ticks - k0
            a["lat"].append(stats.recent()[-n:] if n else np.zeros(0))
            a["ticks"] += n
            a["overruns"] += stats.overruns - o0
            a["carried"] += carried["n"] - c0
            a["slot"] += slot_count() - s0

        for _ in range(args.cycles):
            await _until(lambda: not app.server.clients)
            await asyncio.sleep(args.settle)
            mark = begin()
            await asyncio.sleep(args.window)
            end("bare", mark)
            for mode in modes:
                await _until(lambda: not app.server.clients)
                await asyncio.sleep(args.settle)
                send_rate = args.send_rate or limits.message_rate_per_s or 100.0
                proc.stdin.write(
                    f"go {mode} {args.window} {send_rate} {limits.message_burst}\n".encode()
                )
                await proc.stdin.drain()
                line = await proc.stdout.readline()
                assert line.strip() == b"ready", line
                await _until(lambda: len(app.server.clients) >= args.viewers)
                mark = begin()
                line = await proc.stdout.readline()
                assert line.strip() == b"stop", line
                end(mode, mark)
                line = await proc.stdout.readline()
                assert line.startswith(b"done "), line
                got = json.loads(line[5:])
                for key in ("sent", "closed_4429", "connections", "refused", "viewer_batches"):
                    acc[mode][key] += got[key]
        proc.stdin.close()
        await proc.wait()
    finally:
        with contextlib.suppress(ProcessLookupError):
            proc.kill()
        srv = app.server
        server_counters = {
            "refused_connections": srv.refused_connections,
            "disconnected_rate": srv.disconnected_rate,
            "messages_dropped": srv.messages_dropped,
        }
        await app.stop()

    def summary(mode: str) -> dict[str, Any]:
        a = acc[mode]
        lat = np.concatenate(a["lat"]) if a["lat"] else np.zeros(1)
        out: dict[str, Any] = {
            "lateness_p50_us": round(float(np.percentile(lat, 50)) * 1e6, 1),
            "lateness_p99_us": round(float(np.percentile(lat, 99)) * 1e6, 1),
            "lateness_mean_us": round(float(lat.mean()) * 1e6, 1),
            "overrun_fraction": round(a["overruns"] / max(1, a["ticks"]), 5),
            "loop_hz": round(a["ticks"] / a["time"], 1) if a["time"] else None,
            "ticks": a["ticks"],
            # The gateway's event-loop thread, where commands are carried out: the
            # GIL time the tick thread competes with.
            "event_loop_cpu_ms_per_s": round(a["cpu"] / a["time"] * 1e3, 2) if a["time"] else None,
        }
        if mode not in ("bare", "viewers"):
            out.update(
                {
                    "flooder_sent_per_s": round(a["sent"] / a["time"], 1),
                    # Through the gateway process (commands) and through the
                    # shared-memory limb slot (gateway.stream.limbslot).
                    "carried_out_per_s": round((a["carried"] + a["slot"]) / a["time"], 1),
                    "gateway_process_commands_per_s": round(a["carried"] / a["time"], 1),
                    "limb_slot_writes_per_s": round(a["slot"] / a["time"], 1),
                    "flooder_connections": a["connections"],
                    "closed_4429": a["closed_4429"],
                }
            )
        if mode != "bare":
            out["viewer_batches_per_s"] = round(a["viewer_batches"] / a["time"] / args.viewers, 1)
        return out

    result: dict[str, Any] = {m: summary(m) for m in acc}
    bare_p99 = result["bare"]["lateness_p99_us"]
    bare_mean = result["bare"]["lateness_mean_us"]
    for mode in modes:
        r = result[mode]
        r["ratio_p99"] = round(r["lateness_p99_us"] / bare_p99, 3) if bare_p99 else None
        r["ratio_mean"] = round(r["lateness_mean_us"] / bare_mean, 3) if bare_mean else None
        if limited and mode != "viewers":
            r["goal_ratio"] = GOAL_LATENESS_RATIO
            r["ok"] = bool(r["ratio_p99"] is not None and r["ratio_p99"] <= GOAL_LATENESS_RATIO)
    result["limits"] = {
        "max_connections": limits.max_connections,
        "max_connections_per_address": limits.max_connections_per_address,
        "message_rate_per_s": limits.message_rate_per_s,
        "message_burst": limits.message_burst,
        "overflow_close": limits.overflow_close,
        "overflow_ban_s": limits.overflow_ban_s,
        "limb_input_spacing_s": limits.limb_input_spacing_s,
    }
    result["server"] = server_counters
    result["limb_path"] = "slot" if limb_slot else "ipc"
    return result


async def _main(args: argparse.Namespace) -> dict[str, Any]:
    out: dict[str, Any] = {
        "bench": "ws_limits",
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count()},
        "config": {
            "viewers": args.viewers,
            "cycles": args.cycles,
            "window_s": args.window,
            "message": "limb_input velocity_dps 0 (interactive simulator)",
        },
    }
    if args.limb_path in ("slot", "both"):
        out["limited"] = await _run_gateway(args, limited=True, limb_slot=True)
    if args.limb_path in ("ipc", "both"):
        key = "limited" if args.limb_path == "ipc" else "limited_ipc"
        out[key] = await _run_gateway(args, limited=True, limb_slot=False)
    if not args.no_old:
        # Before the limits, limb_input also went through the gateway process.
        out["unlimited_old_behaviour"] = await _run_gateway(args, limited=False, limb_slot=False)
    lim = out["limited"]
    out["ok"] = all(lim[m].get("ok", True) for m in ("at_limit", "flood") if m in lim)
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--cycles", type=int, default=4, help="alternating windows of each condition")
    p.add_argument("--window", type=float, default=3.0, help="seconds per window")
    p.add_argument(
        "--settle",
        type=float,
        default=0.5,
        help="seconds after the clients left before the next window",
    )
    p.add_argument("--warmup", type=float, default=2.0)
    p.add_argument("--viewers", type=int, default=20)
    p.add_argument(
        "--limb-path",
        choices=("slot", "ipc", "both"),
        default="slot",
        help="how limb_input reaches the tick: the shared-memory slot (deployed), through "
        "the gateway process over IPC (before), or both, one gateway after the other",
    )
    p.add_argument(
        "--modes",
        default="viewers,at_limit,flood",
        help="loaded conditions of the limited gateway (comma-separated)",
    )
    p.add_argument("--rate", type=float, default=None, help="override the message rate (/s)")
    p.add_argument("--burst", type=int, default=None, help="override the message burst")
    p.add_argument(
        "--send-rate",
        type=float,
        default=None,
        help="at_limit: the sender's rate (/s; default: the limit's)",
    )
    p.add_argument("--overflow-close", type=int, default=None, help=argparse.SUPPRESS)
    p.add_argument(
        "--no-old",
        action="store_true",
        help="skip the gateway with the limits off (the behaviour before them)",
    )
    p.add_argument("--client-mode", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--port", type=int, default=0, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.client_mode:
        client_main(args.port, args.viewers)
        return
    import logging

    logging.basicConfig(level=logging.ERROR, stream=sys.stderr)
    print(json.dumps(asyncio.run(_main(args))))


if __name__ == "__main__":
    main()
