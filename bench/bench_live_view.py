"""Live view benchmark in Chromium (DESIGN §4: ≥ 55 fps, script ≤ 4 ms per frame).

Prints ONE JSON object; not a test.

Starts a simulator gateway (subprocess, as `make run` does) and a backend
serving the built front end, signs in, opens /train, starts a live task (an
inline 30 s task, so the band and both traces are drawn throughout) and then,
for ``--seconds`` of the task, measures in headless Chromium:

* fps from the page's own requestAnimationFrame timestamps (a separate rAF
  loop injected by the bench, independent of the renderer) and from the
  renderer's frame intervals;
* the renderer's draw time per frame (performance.now() around draw(),
  exposed on ``window.__duetLive``): p50 / p95 / max;
* all main-thread script per frame: Chrome DevTools Protocol
  ``Performance.getMetrics`` ScriptDuration delta over the window ÷ frames
  (includes websocket JSON parsing, the ring pushes and React's slow chrome).

Headless Chromium runs with --headless=new --disable-gpu (software raster);
rAF is display-paced at 60 Hz there, so fps ≈ 60 is the ceiling. Figures come
from a shared, noisy VM: read them as orders of magnitude.

    .venv/bin/python bench/bench_live_view.py [--seconds 10] [--width W --height H] [--no-large]

The canvas backing store is capped at 1 Mpx (renderer.ts MAX_PIXELS), so a
large screen costs about what a 1330 × 750 canvas does.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import platform
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

FPS_GOAL = 55.0
SCRIPT_GOAL_MS = 4.0

BENCH_SPEC: dict[str, Any] = {
    "name": "bench-live",
    "phases": [
        {
            "name": "bench",
            "mode": "active-assisted",
            "direction": "left-to-right",
            "practice_runs": 0,
            "rest_s": 1.0,
            "max_attempts_per_task": 1,
            "tasks": [{"speed_dps": 10.0, "peaks_deg": [40.0, 55.0, 30.0], "duration_s": 40.0}],
        }
    ],
    "rest_between_phases_s": 0.0,
}

RAF_PROBE = """() => {
  window.__benchRaf = [];
  const loop = (ts) => {
    window.__benchRaf.push(ts);
    if (window.__benchRaf.length < 100000) requestAnimationFrame(loop);
  };
  requestAnimationFrame(loop);
}"""


def percentile(values: list[float], p: float) -> float:
    s = sorted(values)
    if not s:
        return float("nan")
    k = min(len(s) - 1, max(0, math.ceil(p / 100 * len(s)) - 1))
    return s[k]


def metric(metrics: dict[str, Any], name: str) -> float:
    for m in metrics["metrics"]:
        if m["name"] == name:
            return float(m["value"])
    return float("nan")


def measure(page: Any, seconds: float) -> dict[str, Any]:
    cdp = page.context.new_cdp_session(page)
    cdp.send("Performance.enable", {"timeDomain": "timeTicks"})
    page.evaluate("() => window.__duetLive.reset()")
    page.evaluate(RAF_PROBE)
    m0 = cdp.send("Performance.getMetrics")
    s0 = page.evaluate("() => window.__duetLive.stats()")
    time.sleep(seconds)
    m1 = cdp.send("Performance.getMetrics")
    stats = page.evaluate("() => window.__duetLive.stats()")
    raf: list[float] = page.evaluate("() => window.__benchRaf")
    intervals = [b - a for a, b in itertools.pairwise(raf)]
    raf_fps = 1000 * len(intervals) / sum(intervals) if intervals else 0.0
    frames = max(1, len(intervals))
    script_s = metric(m1, "ScriptDuration") - metric(m0, "ScriptDuration")
    task_s = metric(m1, "TaskDuration") - metric(m0, "TaskDuration")
    return {
        "window_s": seconds,
        "raf_frames": len(raf),
        "fps_raf": round(raf_fps, 2),
        "frame_interval_ms_p95": round(percentile(intervals, 95), 2),
        "frame_interval_ms_max": round(max(intervals), 2) if intervals else None,
        "renderer_fps": round(stats["fps"], 2),
        "renderer_frames_drawn": stats["drawn"],
        "draw_ms_p50": round(stats["drawMsP50"], 3),
        "draw_ms_p95": round(stats["drawMsP95"], 3),
        "draw_ms_max": round(stats["drawMsMax"], 3),
        "script_ms_per_frame_mean": round(1000 * script_s / frames, 3),
        "main_thread_task_ms_per_frame_mean": round(1000 * task_s / frames, 3),
        "batches_received": stats["batches"] - s0["batches"],
        "samples_received": stats["samples"] - s0["samples"],
    }


BENCH_EMAIL, BENCH_PASSWORD = "bench@clinic.test", "bench-password-123"


@dataclass
class BenchStack:
    """A backend serving the built front end and a simulator gateway it points browsers at."""

    backend: Any
    gateway: Any
    database_url: str

    @property
    def url(self) -> str:
        return str(self.backend.url)


@contextmanager
def bench_stack(seed: Callable[[Any], None] | None = None) -> Iterator[BenchStack]:
    """Start the stack (gateway as a subprocess, as `make run` does) with one therapist
    (BENCH_EMAIL) in a fresh SQLite file; ``seed(db)`` may add rows in the same transaction."""
    import logging

    from backend.db.migrate import upgrade
    from backend.db.session import create_db_engine, make_session_factory
    from backend.services.users import create_user
    from tests.e2e.conftest import free_port
    from tests.e2e.gateway_fixtures import start_gateway
    from tests.live_backend import start_backend

    work = Path(tempfile.mkdtemp(prefix="duet-bench-live-"))
    database_url = f"sqlite:///{work / 'duet.db'}"
    logging.disable(logging.WARNING)
    upgrade(database_url)
    engine = create_db_engine(database_url)
    with make_session_factory(engine)() as session, session.begin():
        create_user(
            session, email=BENCH_EMAIL, password=BENCH_PASSWORD, role="therapist", full_name="Bench"
        )
        if seed is not None:
            seed(session)
    engine.dispose()
    gw_port = free_port()
    backend = start_backend(
        database_url,
        frontend_dist=ROOT / "frontend" / "dist",
        gateway_ws_url=f"ws://127.0.0.1:{gw_port}/ws",
    )
    try:
        gateway = start_gateway(gw_port, work, [backend.url])
        try:
            yield BenchStack(backend, gateway, database_url)
        finally:
            gateway.stop()
    finally:
        backend.stop()


def sign_in(page: Any, url: str, email: str = BENCH_EMAIL, password: str = BENCH_PASSWORD) -> None:
    page.goto(url + "/login")
    page.get_by_test_id("login-email").fill(email)
    page.get_by_test_id("login-password").fill(password)
    page.get_by_test_id("login-submit").click()
    page.wait_for_function("() => !location.pathname.startsWith('/login')")


def start_live_task(page: Any) -> None:
    """On an open training view: wait for the gateway, start the demo, wait until the task
    runs, then let the band and traces fill the history window."""
    page.wait_for_selector("[data-testid=connection][data-state=open]")
    page.wait_for_selector("[data-testid=start-demo]").click()
    page.wait_for_selector("[data-testid=task-running]", timeout=60_000)
    time.sleep(2.0)


def stop_protocol(stack: BenchStack) -> None:
    """Stop the running protocol (a fresh start for the next run), and let it settle."""
    from websockets.sync.client import connect

    with connect(stack.gateway.ws_url) as ws:
        ws.send(json.dumps({"type": "stop"}))
    time.sleep(2.0)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--width", type=int, default=1280)
    parser.add_argument("--height", type=int, default=720)
    parser.add_argument(
        "--no-large", action="store_true", help="skip the large-screen run (2560×1440)"
    )
    args = parser.parse_args()

    from playwright.sync_api import sync_playwright

    from tests.conftest import CHROMIUM
    from tests.e2e.conftest import CHROMIUM_ARGS
    from tests.e2e.gateway_fixtures import spec_query

    sizes = [(args.width, args.height)] + ([] if args.no_large else [(2560, 1440)])
    results: dict[str, Any] = {}
    with bench_stack() as stack, sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        for width, height in sizes:
            page = browser.new_page(viewport={"width": width, "height": height})
            page.set_default_timeout(30_000)
            sign_in(page, stack.url)
            page.goto(stack.url + "/train" + spec_query(BENCH_SPEC))
            start_live_task(page)
            results[f"{width}x{height}"] = measure(page, args.seconds)
            page.close()
            stop_protocol(stack)
        browser.close()

    out = {
        "bench": "live_view",
        "what": "training view in headless Chromium (--headless=new --disable-gpu), simulator "
        "gateway streaming a live task (1 kHz samples in 50 Hz batches)",
        "chromium": CHROMIUM,
        "platform": platform.platform(),
        "results": results,
        "goals": {
            "fps_min": FPS_GOAL,
            "script_ms_per_frame_max": SCRIPT_GOAL_MS,
            **{
                size: {
                    "fps_ok": r["fps_raf"] >= FPS_GOAL,
                    "draw_p95_ok": r["draw_ms_p95"] <= SCRIPT_GOAL_MS,
                    "script_mean_ok": r["script_ms_per_frame_mean"] <= SCRIPT_GOAL_MS,
                }
                for size, r in results.items()
            },
        },
    }
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
