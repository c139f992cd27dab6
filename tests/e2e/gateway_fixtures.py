"""A real gateway (simulated rig) as a subprocess, and a backend that points browsers at it.

Used by the live-view browser tests (test_training_browser.py,
test_console_browser.py). The gateway runs exactly as `make run` starts it
(`python -m gateway --rig sim --ws-port P`, DUET_ENV=development, so loopback
clients need no ticket), with its outbox in a temporary directory and the
backend's origin allowed for the websocket.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from tests.e2e.conftest import ROOT, THERAPIST_EMAIL, THERAPIST_PASSWORD, free_port
from tests.live_backend import LiveBackend, start_backend
from tests.support.waiting import eventually

#: A short protocol for tests: 2 tasks of 8 s, 1 s rests, no practice, no retries.
SHORT_SPEC: dict[str, Any] = {
    "name": "e2e-short",
    "phases": [
        {
            "name": "short",
            "mode": "active-assisted",
            "direction": "left-to-right",
            "practice_runs": 0,
            "rest_s": 1.0,
            "max_attempts_per_task": 1,
            "tasks": [
                {"speed_dps": 20.0, "peaks_deg": [30.0], "duration_s": 8.0, "lead_in_s": 1.0},
                {"speed_dps": 20.0, "peaks_deg": [25.0], "duration_s": 8.0, "lead_in_s": 1.0},
            ],
        }
    ],
    "rest_between_phases_s": 0.0,
}


def spec_query(spec: dict[str, Any]) -> str:
    """`?spec=` for the training page (it sends this inline protocol instead of quick-demo)."""
    from urllib.parse import quote

    return "?spec=" + quote(json.dumps(spec, separators=(",", ":")))


@dataclass
class Gateway:
    port: int
    process: subprocess.Popen[bytes]
    log_path: Path

    @property
    def ws_url(self) -> str:
        return f"ws://127.0.0.1:{self.port}/ws"

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout=5)


def _wait_listening(port: int, process: subprocess.Popen[bytes], log_path: Path) -> None:
    def listening() -> bool:
        if process.poll() is not None:
            raise AssertionError(f"gateway exited ({process.returncode}):\n{log_path.read_text()}")
        with socket.socket() as sock:
            sock.settimeout(0.2)
            return sock.connect_ex(("127.0.0.1", port)) == 0

    eventually(
        listening,
        f"the gateway to listen on {port}",
        timeout_s=60,
        interval_s=0.05,
        detail=log_path.read_text,
    )


def start_gateway(
    port: int,
    workdir: Path,
    origins: list[str],
    *,
    interactive: bool = False,
    backend_url: str | None = None,
    rig_token: str | None = None,
) -> Gateway:
    env = os.environ.copy()
    env.update(
        {
            "DUET_ENV": "development",
            "DUET_GATEWAY_OUTBOX": str(workdir / "outbox"),
            "DUET_GATEWAY_ALLOWED_ORIGINS": ",".join(origins),
            "PYTHONUNBUFFERED": "1",
        }
    )
    for key in ("DUET_BACKEND_URL", "DUET_RIG_TOKEN"):
        env.pop(key, None)
    if backend_url and rig_token:
        env["DUET_BACKEND_URL"] = backend_url
        env["DUET_RIG_TOKEN"] = rig_token
    args = [sys.executable, "-m", "gateway", "--rig", "sim", "--ws-port", str(port)]
    if interactive:
        args.append("--interactive")
    log_path = workdir / f"gateway-{port}-{time.monotonic_ns()}.log"
    with log_path.open("wb") as log:
        process = subprocess.Popen(args, cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT)
    _wait_listening(port, process, log_path)
    return Gateway(port, process, log_path)


@dataclass
class LiveStack:
    """A backend (serving the built front end) whose config points at `gateway_port`."""

    backend: LiveBackend
    gateway_port: int
    workdir: Path

    @property
    def url(self) -> str:
        return self.backend.url

    @property
    def database_url(self) -> str:
        return self.backend.database_url


@pytest.fixture(scope="session")
def live_stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveStack]:
    from backend.db.migrate import upgrade
    from backend.db.session import create_db_engine, make_session_factory
    from backend.services.users import create_user
    from tests.conftest import require

    dist = ROOT / "frontend" / "dist"
    require((dist / "index.html").is_file(), "frontend not built (run make setup)")
    workdir = tmp_path_factory.mktemp("live")
    database_url = f"sqlite:///{workdir / 'duet.db'}"
    upgrade(database_url)
    engine = create_db_engine(database_url)
    with make_session_factory(engine)() as session, session.begin():
        create_user(
            session,
            email=THERAPIST_EMAIL,
            password=THERAPIST_PASSWORD,
            role="therapist",
            full_name="Test Therapist",
        )
    engine.dispose()
    gateway_port = free_port()
    backend = start_backend(
        database_url,
        frontend_dist=dist,
        gateway_ws_url=f"ws://127.0.0.1:{gateway_port}/ws",
    )
    yield LiveStack(backend, gateway_port, workdir)
    backend.stop()


GatewayFactory = Callable[..., Gateway]


@pytest.fixture
def gateway_factory(live_stack: LiveStack) -> Iterator[GatewayFactory]:
    """Start a fresh gateway on the stack's port (one per test: no state leaks)."""
    started: list[Gateway] = []
    origin = live_stack.url

    def factory(**kwargs: Any) -> Gateway:
        gw = start_gateway(live_stack.gateway_port, live_stack.workdir, [origin], **kwargs)
        started.append(gw)
        return gw

    yield factory
    for gw in started:
        gw.stop()


@pytest.fixture
def gateway(gateway_factory: GatewayFactory) -> Gateway:
    return gateway_factory()


def sign_in(page: Any, stack: LiveStack, path: str) -> None:
    """Sign in as the test therapist, then open `path`."""
    page.goto(stack.url + "/login")
    page.get_by_test_id("login-email").fill(THERAPIST_EMAIL)
    page.get_by_test_id("login-password").fill(THERAPIST_PASSWORD)
    page.get_by_test_id("login-submit").click()
    page.wait_for_function("() => !location.pathname.startsWith('/login')")
    page.goto(stack.url + path)


def ws_state(ws_url: str, origin: str | None = None, timeout_s: float = 5.0) -> dict[str, Any]:
    """The gateway's current `state` message, read with a Python websockets client."""
    from websockets.sync.client import connect

    with connect(ws_url, open_timeout=timeout_s, origin=origin) as ws:  # type: ignore[arg-type]
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            msg = json.loads(ws.recv(timeout=timeout_s))
            if msg.get("type") == "state":
                return dict(msg)
    raise TimeoutError("no state message")


def wait_for_state(
    ws_url: str, predicate: Callable[[dict[str, Any]], bool], what: str, timeout_s: float = 20.0
) -> dict[str, Any]:
    """The first `state` message that satisfies ``predicate``, from one connection.

    The gateway sends state on every change and at least once a second, so a
    command the page just sent shows up here without polling the page; a busy
    machine only makes it later, never wrong.
    """
    from websockets.sync.client import connect

    last: dict[str, Any] | None = None
    with connect(ws_url, open_timeout=timeout_s) as ws:
        deadline = time.monotonic() + timeout_s
        while (remaining := deadline - time.monotonic()) > 0:
            try:
                msg = json.loads(ws.recv(timeout=remaining))
            except TimeoutError:
                break
            if msg.get("type") == "state":
                last = dict(msg)
                if predicate(last):
                    return last
    raise AssertionError(f"gateway state never showed {what}; last state: {last}")
