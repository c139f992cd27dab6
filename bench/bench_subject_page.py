"""Subject page in Chromium: charts drawn within 500 ms of navigation (issue 13).

Prints ONE JSON object; not a test (like every bench here, it reports and does
not assert: the figure has its goal beside it and a ``pass`` flag).

One subject with 24 sessions × 14 task attempts is seeded with bench_dashboards'
seed (the same rows as the dashboards API bench, for one subject) into a fresh
SQLite file; a backend serves the built front end. Signed in as a therapist,
headless Chromium opens the subject page (``/subjects/<id>``; the older
``/subjects/<id>/progress`` if that route is not the subject page) again and
again with a full page load, and an init script records ``performance.now()``
(milliseconds since the navigation started, the document's time origin) in the
first animation frame in which every chart of the page has its uPlot canvas
laid out. "Every chart" is the number of chart figures the page settles on in
a warm-up load. The bundle is in the browser's cache after the warm-up, as for
a therapist going from subject to subject.

    .venv/bin/python bench/bench_subject_page.py [--runs 7]
"""

from __future__ import annotations

import argparse
import json
import logging
import platform
import random
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

import bench_dashboards  # noqa: E402

GOAL_MS = 500.0
EMAIL, PASSWORD = "bench-subject@clinic.test", "bench-password-123"
CHARTS = "figure.chart"

#: Before any page script: watch every frame until `window.__benchExpect` charts have a
#: laid-out canvas, then keep the time (ms since navigation start) in `__benchChartsAt`.
CHART_PROBE = """
window.__benchChartsAt = null;
(() => {
  const tick = () => {
    const want = window.__benchExpect || Number(sessionStorage.getItem('benchExpect') || 0);
    if (want > 0) {
      const drawn = [...document.querySelectorAll('CHARTS')].filter((f) => {
        const c = f.querySelector('canvas');
        return c && c.width > 0 && c.height > 0;
      }).length;
      if (drawn >= want) { window.__benchChartsAt = performance.now(); return; }
    }
    requestAnimationFrame(tick);
  };
  requestAnimationFrame(tick);
})();
""".replace("CHARTS", CHARTS)


def seed_one_subject(database_url: str) -> int:
    """bench_dashboards' rows for one subject: 24 sessions × 14 attempts (2 phases × 7)."""
    from backend.db.session import create_db_engine, make_session_factory
    from backend.services.users import create_user

    bench_dashboards.N_SUBJECTS = 1
    engine = create_db_engine(database_url)
    try:
        ids = bench_dashboards.seed(engine, random.Random(13))
        with make_session_factory(engine)() as session, session.begin():
            create_user(
                session, email=EMAIL, password=PASSWORD, role="therapist", full_name="Bench"
            )
    finally:
        engine.dispose()
    return int(ids["subject_ids"][0])


def settled_chart_count(page: Any) -> int:
    """Charts on the page once nothing more appears for a second (the warm-up load)."""
    last, stable_since = -1, time.monotonic()
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        n = int(page.evaluate(f"() => document.querySelectorAll('{CHARTS} canvas').length"))
        if n != last:
            last, stable_since = n, time.monotonic()
        elif n > 0 and time.monotonic() - stable_since > 1.0:
            return n
        time.sleep(0.1)
    return max(last, 0)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--width", type=int, default=1280)
    parser.add_argument("--height", type=int, default=720)
    args = parser.parse_args()

    from playwright.sync_api import sync_playwright

    from backend.db.migrate import upgrade
    from tests.conftest import CHROMIUM
    from tests.e2e.conftest import CHROMIUM_ARGS
    from tests.live_backend import start_backend

    logging.disable(logging.WARNING)
    work = Path(tempfile.mkdtemp(prefix="duet-bench-subject-"))
    database_url = f"sqlite:///{work / 'duet.db'}"
    upgrade(database_url)
    subject_id = seed_one_subject(database_url)
    backend = start_backend(database_url, frontend_dist=ROOT / "frontend" / "dist")
    runs: list[dict[str, float]] = []
    path = f"/subjects/{subject_id}"
    charts = 0
    try:
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={"width": args.width, "height": args.height})
            page.set_default_timeout(30_000)
            page.goto(backend.url + "/login")
            page.get_by_test_id("login-email").fill(EMAIL)
            page.get_by_test_id("login-password").fill(PASSWORD)
            page.get_by_test_id("login-submit").click()
            page.wait_for_function("() => !location.pathname.startsWith('/login')")
            page.add_init_script(CHART_PROBE)
            # Warm-up: which route is the subject page, and how many charts it draws.
            page.goto(backend.url + path)
            try:
                page.get_by_test_id("trend-charts").wait_for(timeout=15_000)
            except Exception:
                path = f"/subjects/{subject_id}/progress"
                page.goto(backend.url + path)
                page.get_by_test_id("trend-charts").wait_for()
            charts = settled_chart_count(page)
            page.evaluate(f"() => sessionStorage.setItem('benchExpect', '{charts}')")
            for _ in range(args.runs):
                page.goto(backend.url + path)
                page.wait_for_function("() => window.__benchChartsAt !== null", timeout=30_000)
                timing = page.evaluate(
                    """() => {
                      const nav = performance.getEntriesByType('navigation')[0];
                      return {
                        charts_drawn_ms: window.__benchChartsAt,
                        response_end_ms: nav.responseEnd,
                        dom_content_loaded_ms: nav.domContentLoadedEventEnd,
                        api_requests: performance.getEntriesByType('resource')
                          .filter((r) => r.name.includes('/api/')).length,
                        api_last_response_end_ms: Math.max(0, ...performance
                          .getEntriesByType('resource').filter((r) => r.name.includes('/api/'))
                          .map((r) => r.responseEnd)),
                      };
                    }"""
                )
                runs.append({k: round(float(v), 1) for k, v in timing.items()})
            browser.close()
    finally:
        backend.stop()

    drawn = sorted(r["charts_drawn_ms"] for r in runs)
    median = round(statistics.median(drawn), 1) if drawn else None
    out = {
        "bench": "subject_page",
        "what": "subject page in headless Chromium (--headless=new --disable-gpu): ms from "
        "navigation start to every chart's uPlot canvas laid out, full page load, bundle "
        f"cached; 1 subject × {bench_dashboards.N_SESSIONS} sessions × "
        f"{bench_dashboards.N_TASKS} tasks, SQLite, {args.width}x{args.height}",
        "chromium": CHROMIUM,
        "platform": platform.platform(),
        "path": path.replace(str(subject_id), "<id>"),
        "charts": charts,
        "runs": runs,
        "charts_drawn_ms": {
            "median": median,
            "max": drawn[-1] if drawn else None,
            "goal_max": GOAL_MS,
            "pass": median is not None and charts > 0 and median <= GOAL_MS,
        },
    }
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
