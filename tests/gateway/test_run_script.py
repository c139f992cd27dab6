"""scripts/run.sh (``make run``) for real, on free non-default ports.

The stack is started exactly as a newcomer starts it, with the database, the
gateway outbox and run.sh's own files (rig token, demo outboxes) moved to a
temporary directory. Checked here:

* ``DUET_PORT`` other than 8000: the browser's origin (the backend's, in its
  127.0.0.1 and localhost forms) may open the gateway websocket; any other
  origin gets an ``error`` frame naming it and close 4403;
* a killed gateway (SIGKILL) comes back under its supervisor while the
  backend keeps answering ``/api/v1/health``;
* Ctrl-C (SIGINT to the whole process group, as a terminal sends it) stops
  every process, and run.sh exits 0 (so ``make run`` reports no error); so does
  SIGTERM;
* a heartbeat prints no INFO line (neither uvicorn's access line nor httpx's);
* "Duet is running" is printed only once both the backend and the gateway
  answer: with the gateway's port taken, run.sh says plainly that the gateway
  is not accepting connections instead.

No wall-clock assertions: every wait is "until it happens, or fail after a
generous deadline".
"""

from __future__ import annotations

import asyncio
import json
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed

from tests.live_backend import free_port
from tests.support.waiting import eventually

ROOT = Path(__file__).resolve().parents[2]
DEADLINE_S = 90.0

pytestmark = pytest.mark.skipif(
    not (ROOT / ".venv" / "bin" / "python").exists(), reason="run.sh uses .venv/bin/python"
)


@dataclass
class RunScript:
    process: subprocess.Popen[bytes]
    port: int
    ws_port: int
    log: Path

    @property
    def origin(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def output(self) -> str:
        return self.log.read_text(errors="replace")


def _children(pid: int) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        # pid (comm) state ppid ...: comm may hold spaces, so split after its ")".
        if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
            found.append(int(entry.name))
    return found


def _cmdline(pid: int) -> list[str]:
    try:
        return (Path("/proc") / str(pid) / "cmdline").read_bytes().decode().split("\0")
    except OSError:
        return []


def gateway_pid(run: RunScript) -> int | None:
    """The gateway under the supervisor: run.sh → supervise → gateway."""
    for child in _children(run.process.pid):
        if "supervise" in _cmdline(child):
            kids = [k for k in _children(child) if "gateway" in _cmdline(k)]
            return kids[0] if kids else None
    return None


def health(run: RunScript) -> int:
    with urllib.request.urlopen(f"http://127.0.0.1:{run.port}/api/v1/health", timeout=5) as r:
        return int(r.status)


def wait_until(cond: Callable[[], object], what: str, run: RunScript) -> None:
    """:func:`eventually`, failing at once if run.sh exits; OSError is "not yet"."""

    def probe() -> object:
        if run.process.poll() is not None:
            raise AssertionError(f"run.sh exited ({run.process.returncode}):\n{run.output()}")
        return cond()

    eventually(
        probe, what, timeout_s=DEADLINE_S, interval_s=0.1, ignoring=(OSError,), detail=run.output
    )


async def first_message(run: RunScript, origin: str) -> tuple[dict[str, object], int | None, str]:
    """Open the websocket as a browser on ``origin``; its first message and how it closed."""
    async with connect(f"ws://127.0.0.1:{run.ws_port}/ws", origin=origin) as ws:  # type: ignore[arg-type]
        first = json.loads(await asyncio.wait_for(ws.recv(), 20))
        if first["type"] == "error":
            with pytest.raises(ConnectionClosed):
                await asyncio.wait_for(ws.recv(), 20)
        return first, ws.close_code, ws.close_reason or ""


def listening(run: RunScript) -> bool:
    hello, _, _ = asyncio.run(first_message(run, run.origin))
    return hello["type"] == "hello"


def start_run_script(
    tmp_path: Path, ws_port: int | None = None, wait_for_gateway: bool = True
) -> Iterator[RunScript]:
    port, ws_port = free_port(), ws_port or free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("DUET_")}
    env.update(
        {
            "DUET_PORT": str(port),
            "DUET_GATEWAY_WS_PORT": str(ws_port),
            "DUET_DATABASE_URL": f"sqlite:///{tmp_path / 'duet.db'}",
            "DUET_GATEWAY_OUTBOX": str(tmp_path / "outbox"),
            "DUET_RECORDINGS_DIR": str(tmp_path / "recordings"),
            "DUET_RUN_DIR": str(tmp_path / "run"),
            "PYTHONUNBUFFERED": "1",
        }
    )
    # Seeded beforehand, so run.sh finds "existing" and skips the three demo runs
    # (CPU on a shared 2-core machine that says nothing about what is tested here).
    py = str(ROOT / ".venv" / "bin" / "python")
    token = str(tmp_path / "run" / "sim-rig.token")
    for args in (["migrate"], ["demo-seed", "--token-file", token]):
        subprocess.run(
            [py, "-m", "backend", *args], cwd=ROOT, env=env, check=True, capture_output=True
        )
    log = tmp_path / "run.log"
    with log.open("wb") as out:
        process = subprocess.Popen(
            ["bash", str(ROOT / "scripts" / "run.sh")],
            cwd=ROOT,
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
        )
    run = RunScript(process, port, ws_port, log)
    try:
        wait_until(lambda: health(run) == 200, "the backend", run)
        if wait_for_gateway:
            wait_until(lambda: listening(run), "the gateway", run)
            wait_until(lambda: "Duet is running" in run.output(), "the banner", run)
        yield run
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()


@pytest.fixture(scope="module")
def run_script(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RunScript]:
    """One stack for the origin and restart tests (a start costs ~20 s of a 2-core machine)."""
    yield from start_run_script(tmp_path_factory.mktemp("run"))


@pytest.fixture
def own_run_script(tmp_path: Path) -> Iterator[RunScript]:
    yield from start_run_script(tmp_path)


def test_the_backends_origin_is_allowed_and_another_is_named_when_refused(
    run_script: RunScript,
) -> None:
    run = run_script
    for origin in (run.origin, f"http://localhost:{run.port}"):
        hello, _, _ = asyncio.run(first_message(run, origin))
        assert hello["type"] == "hello", origin
    other = f"http://127.0.0.1:{run.port + 1 if run.port < 65535 else run.port - 1}"
    error, code, reason = asyncio.run(first_message(run, other))
    assert error["type"] == "error" and error["field"] == "origin"
    assert other in str(error["message"])
    assert (code, reason) == (4403, f"origin not allowed: {other}")


def test_a_killed_gateway_comes_back_and_the_backend_stays_up(run_script: RunScript) -> None:
    run = run_script
    first = gateway_pid(run)
    assert first is not None, run.output()
    os.kill(first, signal.SIGKILL)
    wait_until(
        lambda: not Path(f"/proc/{first}").exists() or gateway_pid(run) != first,
        "the gateway to die",
        run,
    )
    # The backend did not go down with it (run.sh used to `wait -n` on both).
    assert health(run) == 200
    assert run.process.poll() is None
    wait_until(lambda: (gateway_pid(run) or first) != first, "a new gateway", run)
    wait_until(lambda: listening(run), "the restarted gateway", run)
    assert health(run) == 200
    assert "restarting in" in run.output()


def last_heartbeat(run: RunScript) -> str | None:
    """The sim rig's ``last_seen_at`` in run.sh's database (set by each heartbeat)."""
    import sqlite3

    with sqlite3.connect(run.log.parent / "duet.db") as db:
        row = db.execute("SELECT max(last_seen_at) FROM rigs").fetchone()
    return None if row is None or row[0] is None else str(row[0])


def test_heartbeats_leave_no_info_lines(run_script: RunScript) -> None:
    run = run_script
    wait_until(lambda: last_heartbeat(run) is not None, "a heartbeat", run)
    first = last_heartbeat(run)
    wait_until(lambda: last_heartbeat(run) != first, "the next heartbeat", run)
    out = run.output()
    # Neither the backend's access line nor httpx's request line in the gateway.
    assert "/api/v1/rig/heartbeat" not in out, out
    assert "HTTP Request:" not in out, out
    # The access log itself is still on: run.sh's own health probes are there.
    assert '"GET /api/v1/health HTTP/1.1" 200' in out


@pytest.mark.parametrize("stop_signal", [signal.SIGINT, signal.SIGTERM])
def test_ctrl_c_stops_everything_and_exits_0(
    own_run_script: RunScript, stop_signal: signal.Signals
) -> None:
    run = own_run_script
    group = os.getpgid(run.process.pid)
    members = [p for p in _all_pids() if _pgid(p) == group]
    assert len(members) >= 4  # bash, backend, supervisor, gateway (and its websocket process)
    os.killpg(group, stop_signal)  # SIGINT is what a terminal sends on Ctrl-C
    # 0, not 130/143: `make run` would print "make: *** [Makefile:37: run] Error 130".
    assert run.process.wait(timeout=DEADLINE_S) == 0, run.output()
    deadline = time.monotonic() + DEADLINE_S
    while time.monotonic() < deadline and any(_pgid(p) == group for p in _all_pids()):
        time.sleep(0.1)
    left = [(p, _cmdline(p)) for p in _all_pids() if _pgid(p) == group]
    assert not left, f"still running after Ctrl-C: {left}\n{run.output()}"
    assert "Duet stopped." in run.output()


def test_duet_is_running_is_not_printed_while_the_gateway_does_not_answer(
    tmp_path: Path,
) -> None:
    # A bound, non-listening socket: the gateway cannot bind the port and a
    # connection to it is refused, so the gateway never answers.
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as taken:
        taken.bind(("127.0.0.1", 0))
        ws_port = taken.getsockname()[1]
        stack = start_run_script(tmp_path, ws_port=ws_port, wait_for_gateway=False)
        run = next(stack)
        try:
            wait_until(
                lambda: "accepting connections on ws:" in run.output(),
                "run.sh to give up on the gateway",
                run,
            )
            out = run.output()
            assert "the gateway (simulated rig) is not" in out
            assert f"ws://127.0.0.1:{ws_port}/ws" in out
            assert "Duet is running" not in out
            assert health(run) == 200  # the backend stays up meanwhile
        finally:
            stack.close()


def _all_pids() -> list[int]:
    """Live processes (a zombie has stopped; only its parent's wait is missing)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                state = (entry / "stat").read_text().rsplit(")", 1)[1].split()[0]
            except OSError:
                continue
            if state != "Z":
                pids.append(int(entry.name))
    return pids


def _pgid(pid: int) -> int | None:
    try:
        return os.getpgid(pid)
    except (ProcessLookupError, PermissionError):
        return None


if __name__ == "__main__":  # pragma: no cover
    sys.exit(pytest.main([__file__, "-q"]))
