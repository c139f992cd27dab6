"""Websocket fan-out benchmark (DESIGN §4). Prints ONE JSON object; not a test.

Runs a real GatewayApp (simulator, self-clocked at 1 kHz, realtime requested)
in this process and the browsers in a *separate* process (as browsers are),
then measures, side by side in one run:

* tick → client receive latency, p50/p95: the tick thread stamps
  ``time.perf_counter()`` (CLOCK_MONOTONIC, shared across processes on Linux)
  right after each tick publishes its ring row; a client takes the newest
  sample of each batch it receives and subtracts that tick's stamp from its
  own receive time. Goal p95 ≤ 20 ms.
* message rate per client (batches/s, all messages/s). Goal ≥ 50 batches/s.
* loop lateness p99 with 20 clients, one of them stalled (handshake, then
  never reads), against 0 clients in the same run. Goal ratio ≤ 1.1. The two
  conditions alternate in ``--window`` s windows (``--cycles`` of each) and
  each is pooled, because this VM's own noise drifts over tens of seconds:
  two phases a minute apart compared the drift, not the clients. Beside it,
  the CPU time of the gateway's event-loop thread per second in each
  condition: with the websocket server in its own process (the default) the
  gateway's share of streaming is small, which is what keeps the GIL free for
  the tick thread.
* gateway RSS when the 20 clients are connected and after ``--duration`` s
  with the stalled client. Goal: flat (bounded queues, no growth).

    .venv/bin/python bench/bench_ws.py [--duration 60] [--cycles 6 --window 5] [--clients 20]
                                       [--stream process|in-process]

The stamp wrapper costs the same in both phases, so the ratio compares like
with like. The client process competes for the same 2 shared cores: that is
part of what is measured, and a reason to read ratios, not absolute figures.
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import json
import os
import platform
import socket
import sys
import tempfile
import time
from array import array
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

GOAL_LATENCY_P95_MS = 20.0
GOAL_LATENESS_RATIO = 1.1
GOAL_BATCH_HZ = 50.0
_STAMPS = 1 << 17  # > 2 min of ticks: a stamp is never overwritten before it is read


async def _until(cond: Any, timeout_s: float = 30.0) -> None:
    async with asyncio.timeout(timeout_s):
        while not cond():
            await asyncio.sleep(0.02)


def _rss_kib(pid: int | str | None = "self") -> int:
    if pid is None:
        return 0
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return -1


# ============================================================ client process
def _local_addr(i: int) -> tuple[str, int]:
    """Client i's loopback source address: 8 per address, the gateway's per-address cap."""
    return (f"127.0.0.{2 + i // 8}", 0)


def _stalled(port: int) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    sock.bind(("127.0.0.250", 0))
    sock.connect(("127.0.0.1", port))
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall(
        (
            "GET /ws HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
            f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n"
        ).encode()
    )
    head = b""
    while b"\r\n\r\n" not in head:
        head += sock.recv(1)
    return sock


async def _clients(port: int, n_readers: int, duration_s: float) -> dict[str, Any]:
    from websockets.asyncio.client import connect

    dt = 1e-3
    per: list[dict[str, Any]] = []

    async def reader(i: int) -> None:
        rec: dict[str, Any] = {"batches": 0, "messages": 0, "lat": [], "dropped": 0}
        per.append(rec)
        async with connect(
            f"ws://127.0.0.1:{port}/ws", max_size=None, local_addr=_local_addr(i)
        ) as ws:
            t_end = time.perf_counter() + duration_s
            first: float | None = None
            while True:
                left = t_end - time.perf_counter()
                if left <= 0:
                    break
                try:
                    raw = await asyncio.wait_for(ws.recv(), timeout=left)
                except TimeoutError:
                    break
                now = time.perf_counter()
                rec["messages"] += 1
                if '"samples"' not in raw[:20]:
                    continue
                msg = json.loads(raw)
                if first is None:
                    first = now
                rec["batches"] += 1
                rec["dropped"] += msg["dropped"]
                rec["lat"].append((round(msg["t"][-1] / dt), now))
            rec["span_s"] = (time.perf_counter() - first) if first else 0.0

    stalled = await asyncio.to_thread(_stalled, port)
    try:
        await asyncio.gather(*(reader(i) for i in range(n_readers)))
    finally:
        stalled.close()
    return {"clients": per}


def client_main(port: int, n_readers: int, duration_s: float, out: str, window_s: float) -> None:
    """Phase 1, then one window of streaming per ``go`` line on stdin.

    Results go to a file, not a pipe: the gateway process must not buffer
    them (it would show up in the RSS being measured). Progress lines go to
    stdout: ``phase1`` when phase 1 is over, ``done`` after each window.
    """
    Path(out).write_text(json.dumps(asyncio.run(_clients(port, n_readers, duration_s))))
    print("phase1", flush=True)
    for line in sys.stdin:
        if line.strip() != "go":
            break
        asyncio.run(_clients(port, n_readers, window_s))
        print("done", flush=True)


# =========================================================== gateway process
async def _gateway(args: argparse.Namespace) -> dict[str, Any]:
    from gateway.app import AppOptions, GatewayApp
    from gateway.loop.scheduler import LoopMode
    from gateway.settings import GatewaySettings

    settings = GatewaySettings.standalone(Path(tempfile.mkdtemp(prefix="bench-ws-")))
    app = GatewayApp(
        settings,
        AppOptions(
            port=0,
            loop_mode=LoopMode.SELF_CLOCKED,
            realtime=True,
            stream_process=args.stream == "process",
        ),
    )
    eng = app.engine
    stamps = array("d", bytes(8 * _STAMPS))
    inner = eng.tick

    def stamped_tick(lateness_s: float = 0.0) -> None:
        inner(lateness_s)
        stamps[(eng.ticks - 1) % _STAMPS] = time.perf_counter()  # row just published

    eng.tick = stamped_tick  # type: ignore[method-assign]
    await app.start()
    if args.switch_interval is not None:
        sys.setswitchinterval(args.switch_interval)  # after the engine set its own
    stats = eng.stats
    try:
        await asyncio.sleep(args.warmup)
        # ---- phase 1: N readers + 1 stalled, in another process, --duration s:
        # latency, message rate and memory.
        out_path = settings.gateway_outbox / "clients.json"
        proc = await asyncio.create_subprocess_exec(
            sys.executable,
            __file__,
            "--client-mode",
            "--port",
            str(app.port),
            "--clients",
            str(args.clients - 1),
            "--duration",
            str(args.duration),
            "--window",
            str(args.window),
            "--out",
            str(out_path),
            cwd=str(ROOT),
            stdin=asyncio.subprocess.PIPE,
            stdout=asyncio.subprocess.PIPE,
        )
        assert proc.stdin is not None and proc.stdout is not None
        await _until(lambda: len(app.server.clients) >= args.clients)
        srv = app.server
        ws_pid = getattr(srv, "pid", None)  # the websocket process, if it has its own

        def rss() -> int:
            return _rss_kib() + _rss_kib(ws_pid)

        rss_start = rss()
        rss_ws_start = _rss_kib(ws_pid)
        rss_samples: list[int] = []
        max_q = 0
        stalled_session = None
        t_1 = time.perf_counter()
        phase1_over = asyncio.ensure_future(proc.stdout.readline())
        while not phase1_over.done():
            if len(app.server.clients) >= args.clients - 1:  # readers still connected
                rss_samples.append(rss())
            for c in list(app.server.clients):
                max_q = max(max_q, c.queue_len if hasattr(c, "queue_len") else len(c.queue))
                if c.dropped_batches and (
                    stalled_session is None or c.dropped_batches > stalled_session.dropped_batches
                ):
                    stalled_session = c
            await asyncio.wait({phase1_over}, timeout=0.5)
        span_1 = time.perf_counter() - t_1
        rss_end = rss_samples[-1] if rss_samples else rss()
        rss_ws_growth = _rss_kib(ws_pid) - rss_ws_start if ws_pid is not None else None
        result = json.loads(out_path.read_text())

        # ---- phase 2: lateness, 0 clients against 20 (one stalled), in
        # alternating windows. This VM's own noise drifts over tens of
        # seconds (the 0-client p99 alone ranged 0.35-0.78 ms between runs),
        # so the two conditions are sampled in turn and pooled rather than
        # measured a minute apart.
        lat_a: list[np.ndarray] = []
        lat_b: list[np.ndarray] = []
        cpu_a = cpu_b = time_a = time_b = 0.0
        over_a = over_b = 0
        per_cycle: list[float] = []
        for _ in range(args.cycles):
            await _until(lambda: not app.server.clients)
            await asyncio.sleep(args.settle)
            ta, ca, oa, a0 = time.perf_counter(), time.thread_time(), stats.overruns, stats.ticks
            await asyncio.sleep(args.window)
            window_a = stats.recent()[-(stats.ticks - a0) :]
            time_a += time.perf_counter() - ta
            cpu_a += time.thread_time() - ca
            over_a += stats.overruns - oa
            proc.stdin.write(b"go\n")
            await proc.stdin.drain()
            await _until(lambda: len(app.server.clients) >= args.clients)
            tb, cb, ob, b0 = time.perf_counter(), time.thread_time(), stats.overruns, stats.ticks
            line = await proc.stdout.readline()  # the window is over
            assert line.strip() == b"done", line
            window_b = stats.recent()[-(stats.ticks - b0) :]
            time_b += time.perf_counter() - tb
            cpu_b += time.thread_time() - cb
            over_b += stats.overruns - ob
            lat_a.append(window_a)
            lat_b.append(window_b)
            per_cycle.append(float(np.percentile(window_b, 99) / np.percentile(window_a, 99)))
        proc.stdin.close()
        await proc.wait()
    finally:
        await app.stop()

    lat_ms: list[float] = []
    rates: list[float] = []
    msg_rates: list[float] = []
    dropped = 0
    for rec in result["clients"]:
        for tick, recv in rec["lat"]:
            lat_ms.append((recv - stamps[tick % _STAMPS]) * 1e3)
        if rec["span_s"] > 0:
            rates.append(rec["batches"] / rec["span_s"])
            msg_rates.append(rec["messages"] / rec["span_s"])
        dropped += rec["dropped"]
    lat = np.asarray(lat_ms)
    all_a = np.concatenate(lat_a)
    all_b = np.concatenate(lat_b)
    p99_a = float(np.percentile(all_a, 99)) * 1e6
    p99_b = float(np.percentile(all_b, 99)) * 1e6
    return {
        "bench": "ws",
        "machine": {
            "python": platform.python_version(),
            "cpus": os.cpu_count(),
            "realtime": None if eng.realtime is None else str(eng.realtime),
        },
        "config": {
            "stream": args.stream,
            "clients": args.clients,
            "stalled_clients": 1,
            "duration_s": args.duration,
            "lateness_cycles": args.cycles,
            "lateness_window_s": args.window,
            "batch_period_ms": 20.0,
            "switch_interval_s": sys.getswitchinterval(),
        },
        "latency_tick_to_client_ms": {
            "p50": round(float(np.percentile(lat, 50)), 3),
            "p95": round(float(np.percentile(lat, 95)), 3),
            "p99": round(float(np.percentile(lat, 99)), 3),
            "max": round(float(lat.max()), 3),
            "n": int(lat.size),
            "goal_p95": GOAL_LATENCY_P95_MS,
            "ok": bool(np.percentile(lat, 95) <= GOAL_LATENCY_P95_MS),
        },
        "rate_per_reading_client": {
            "batches_per_s_min": round(min(rates), 2),
            "batches_per_s_mean": round(float(np.mean(rates)), 2),
            "messages_per_s_mean": round(float(np.mean(msg_rates)), 2),
            "samples_dropped_total": dropped,
            "goal_batches_per_s": GOAL_BATCH_HZ,
            "ok": bool(min(rates) >= GOAL_BATCH_HZ * 0.95),
        },
        "loop_lateness": {
            "p99_us_0_clients": round(p99_a, 1),
            "p99_us_20_clients": round(p99_b, 1),
            "ratio": round(p99_b / p99_a, 3) if p99_a > 0 else None,
            # Robust to a burst of VM noise landing in one window only.
            "ratio_median_of_cycles": round(float(np.median(per_cycle)), 3),
            "ratio_per_cycle": [round(r, 3) for r in per_cycle],
            "p50_us_0_clients": round(float(np.percentile(all_a, 50)) * 1e6, 1),
            "p50_us_20_clients": round(float(np.percentile(all_b, 50)) * 1e6, 1),
            "event_loop_cpu_ms_per_s_0_clients": round(cpu_a / time_a * 1e3, 2),
            "event_loop_cpu_ms_per_s_20_clients": round(cpu_b / time_b * 1e3, 2),
            "overruns_per_s_0_clients": round(over_a / time_a, 2),
            "overruns_per_s_20_clients": round(over_b / time_b, 2),
            "ticks_0_clients": int(all_a.size),
            "ticks_20_clients": int(all_b.size),
            "goal_ratio": GOAL_LATENESS_RATIO,
            "ok": bool(p99_a > 0 and p99_b / p99_a <= GOAL_LATENESS_RATIO),
        },
        "memory": {
            "rss_kib_clients_connected": rss_start,
            "rss_kib_after": rss_end,
            "growth_kib": rss_end - rss_start,
            "growth_kib_websocket_process": rss_ws_growth,
            "rss_kib_max": max(rss_samples, default=rss_end),
            # Every ~5 s while the readers are connected: a trend, not a step.
            "rss_kib_timeline": rss_samples[::10],
            "over_s": round(span_1, 1),
            "max_client_queue": max_q,
            "queue_bound": srv.config.queue_max,
            "stalled_dropped_batches": None
            if stalled_session is None
            else stalled_session.dropped_batches,
            "disconnected_slow": srv.disconnected_slow,
            "measured": "RSS of the gateway process plus its websocket process",
            "goal": "flat (growth well under 1 MiB)",
            "ok": bool(rss_end - rss_start < 1024),
        },
        "server": {
            "batches": srv.batches,
            "samples_sent": srv.samples_sent,
            "connections": srv.connections,
        },
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument(
        "--duration",
        type=float,
        default=60.0,
        help="seconds with 20 clients (one stalled); default 60",
    )
    p.add_argument(
        "--cycles",
        type=int,
        default=10,
        help="lateness: alternating windows of 0 and 20 clients; default 10",
    )
    p.add_argument(
        "--window", type=float, default=3.0, help="lateness: seconds per window; default 3"
    )
    p.add_argument(
        "--settle",
        type=float,
        default=0.5,
        help="lateness: seconds after the clients left before a 0-client window",
    )
    p.add_argument("--warmup", type=float, default=2.0)
    p.add_argument("--clients", type=int, default=20, help="clients in total, one stalled")
    p.add_argument(
        "--stream",
        choices=("process", "in-process"),
        default="process",
        help="websocket server in its own process (the gateway's default) or "
        "in the gateway process (as before issue 5's fix), for comparison",
    )
    p.add_argument(
        "--switch-interval",
        type=float,
        default=None,
        help="override sys.setswitchinterval (s) to study GIL hand-off",
    )
    p.add_argument("--client-mode", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--port", type=int, default=0, help=argparse.SUPPRESS)
    p.add_argument("--out", default="", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.client_mode:
        client_main(args.port, args.clients, args.duration, args.out, args.window)
        return
    import logging

    logging.basicConfig(level=logging.WARNING, stream=sys.stderr)
    print(json.dumps(asyncio.run(_gateway(args))))


if __name__ == "__main__":
    main()
