"""Training view during a live task, in Chromium (issue 13: ≥ 55 fps, ≤ 4 ms script per frame).

Prints ONE JSON object; not a test (like every bench here, it reports and does
not assert: each figure has its goal beside it and a ``pass`` flag).

The stack is bench_live_view's (a backend serving the built front end and a
simulator gateway started as `make run` starts it, bench_live_view.bench_stack).
The training view is opened the way its two users reach it: a therapist at
/train, and a subject-role login, which lands there by itself (its own subject,
no therapist menus). Each starts the same 40 s inline live task and, while the
task runs, for ``--seconds``:

* frames per second from requestAnimationFrame timestamps (a probe rAF loop,
  independent of the renderer);
* script time per frame: Chrome DevTools Protocol ``Performance.getMetrics``
  ScriptDuration delta over the window ÷ frames (all main-thread script:
  websocket parsing, ring pushes, drawing, React);
* long animation frames (PerformanceObserver 'long-animation-frame', frames
  over 50 ms) and their script time, and 'longtask' entries, as the
  Performance API sees them: how many, and the worst.

Headless Chromium (--headless=new --disable-gpu, software raster) paces rAF at
60 Hz, so fps ≈ 60 is the ceiling; a shared VM makes the figures noisy.

    .venv/bin/python bench/bench_training_view.py [--seconds 10]
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from bench_live_view import (  # noqa: E402
    BENCH_SPEC,
    FPS_GOAL,
    SCRIPT_GOAL_MS,
    bench_stack,
    measure,
    sign_in,
    start_live_task,
    stop_protocol,
)

PATIENT_EMAIL, PATIENT_PASSWORD = "bench-patient@clinic.test", "bench-patient-password"

#: Long animation frames and long tasks seen by the page's own Performance API.
OBSERVER_PROBE = """() => {
  window.__benchLoaf = [];
  window.__benchLongtask = [];
  const watch = (type, sink, map) => {
    try {
      new PerformanceObserver((list) => { for (const e of list.getEntries()) sink.push(map(e)); })
        .observe({ type, buffered: false });
      return true;
    } catch { return false; }
  };
  return {
    loaf: watch('long-animation-frame', window.__benchLoaf, (e) => ({
      duration: e.duration,
      blocking: e.blockingDuration || 0,
      script: (e.scripts || []).reduce((s, x) => s + x.duration, 0),
    })),
    longtask: watch('longtask', window.__benchLongtask, (e) => ({ duration: e.duration })),
  };
}"""


def seed_patient(db: Any) -> None:
    """A subject record and its subject-role login (the patient's own training view)."""
    from backend.db.models import Subject
    from backend.services.users import create_user

    subject = Subject(
        code="BENCH-PATIENT",
        rom_left_min_deg=-10,
        rom_left_max_deg=110,
        rom_right_min_deg=-10,
        rom_right_max_deg=120,
    )
    db.add(subject)
    db.flush()
    user = create_user(
        db,
        email=PATIENT_EMAIL,
        password=PATIENT_PASSWORD,
        role="subject",
        full_name="Bench Patient",
    )
    user.subject_id = subject.id


def start_from_the_console(page: Any, stack: Any) -> None:
    """A subject-role login cannot start a run (the gateway takes that from staff only): the
    therapist's side sends the same inline task (as the console does), the patient's view
    shows it running."""
    from websockets.sync.client import connect

    page.wait_for_selector("[data-testid=connection][data-state=open]")
    with connect(stack.gateway.ws_url, origin=stack.url) as ws:
        ws.send(json.dumps({"type": "start_protocol", "spec": BENCH_SPEC}))
    page.wait_for_selector("[data-testid=task-running]", timeout=60_000)
    time.sleep(2.0)  # band and traces fill the history window


def run_one(page: Any, seconds: float) -> dict[str, Any]:
    observers = page.evaluate(OBSERVER_PROBE)
    figures = measure(page, seconds)
    loaf: list[dict[str, float]] = page.evaluate("() => window.__benchLoaf")
    longtasks: list[dict[str, float]] = page.evaluate("() => window.__benchLongtask")
    frames = max(1, figures["raf_frames"] - 1)
    figures["performance_observer"] = {
        "long_animation_frame_supported": observers["loaf"],
        "long_animation_frames": len(loaf),
        "long_animation_frame_ms_max": round(max((e["duration"] for e in loaf), default=0.0), 1),
        "long_animation_frame_script_ms_per_frame": round(
            sum(e["script"] for e in loaf) / frames, 3
        ),
        "longtask_supported": observers["longtask"],
        "longtasks": len(longtasks),
        "longtask_ms_max": round(max((e["duration"] for e in longtasks), default=0.0), 1),
    }
    fps, script = figures["fps_raf"], figures["script_ms_per_frame_mean"]
    figures["fps"] = {"value": fps, "goal_min": FPS_GOAL, "pass": fps >= FPS_GOAL}
    figures["script_ms_per_frame"] = {
        "value": script,
        "goal_max": SCRIPT_GOAL_MS,
        "pass": script <= SCRIPT_GOAL_MS,
    }
    figures["pass"] = figures["fps"]["pass"] and figures["script_ms_per_frame"]["pass"]
    return figures


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--width", type=int, default=1280)
    parser.add_argument("--height", type=int, default=720)
    args = parser.parse_args()

    from playwright.sync_api import sync_playwright

    from tests.conftest import CHROMIUM
    from tests.e2e.conftest import CHROMIUM_ARGS
    from tests.e2e.gateway_fixtures import spec_query

    results: dict[str, Any] = {}
    notes: dict[str, str] = {}
    with bench_stack(seed_patient) as stack, sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        viewport = {"width": args.width, "height": args.height}
        for who in ("therapist", "subject"):
            page = browser.new_page(viewport=viewport)
            page.set_default_timeout(30_000)
            try:
                if who == "subject":
                    sign_in(page, stack.url, PATIENT_EMAIL, PATIENT_PASSWORD)
                    # A subject-role login lands on its training view by itself.
                    page.wait_for_function(
                        "() => location.pathname.startsWith('/train')", timeout=15_000
                    )
                    start_from_the_console(page, stack)
                else:
                    sign_in(page, stack.url)
                    page.goto(stack.url + "/train" + spec_query(BENCH_SPEC))
                    start_live_task(page)
                results[who] = run_one(page, args.seconds)
            except Exception as exc:  # a bench reports; it does not stop at one view
                notes[who] = f"not measured: {type(exc).__name__}: {str(exc).splitlines()[0]}"
            finally:
                page.close()
            stop_protocol(stack)
        browser.close()

    out = {
        "bench": "training_view",
        "what": "training view in headless Chromium (--headless=new --disable-gpu) during a live "
        "task from the simulator gateway (1 kHz samples in 50 Hz batches), "
        f"{args.width}x{args.height}, {args.seconds:g} s window",
        "chromium": CHROMIUM,
        "platform": platform.platform(),
        "measured_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "goals": {"fps_min": FPS_GOAL, "script_ms_per_frame_max": SCRIPT_GOAL_MS},
        "results": results,
        "notes": notes,
        "pass": bool(results) and not notes and all(r["pass"] for r in results.values()),
    }
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
