"""GatewayApp wiring: protocol runs over the websocket, outbox, backend session, CLI."""

from __future__ import annotations

import asyncio
import hashlib
import json
import math
import os
import re
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import httpx
import pytest
from websockets.asyncio.client import connect

from gateway.app import GatewayApp
from gateway.cli import main
from gateway.loop.scheduler import LoopMode
from gateway.session.backend_client import BackendClient
from gateway.stream.server import BindRefused
from tests.gateway.stream.test_ws_server import (
    Reader,
    make_options,
    make_settings,
    open_reader,
    started,
    until,
)
from training.protocol import get_template

REPO = Path(__file__).resolve().parents[2]
#: Backend session ids are UUIDs; the gateway checks an upload's metadata
#: (contracts.recording.TaskMetadata) before it reaches the outbox.
SESSION_1 = "5b1f0c9e-8d7a-4c2b-9e1f-0a1b2c3d4e51"
SESSION_2 = "5b1f0c9e-8d7a-4c2b-9e1f-0a1b2c3d4e52"


def short_demo() -> dict[str, Any]:
    spec = get_template("quick-demo")
    short = spec.model_copy(update={"phases": [spec.phases[0].model_copy(update={"rest_s": 1.0})]})
    return short.model_dump(mode="json")


# ----------------------------------------------------------------- configuration
def test_development_mode_refuses_a_non_loopback_bind(tmp_path: Path) -> None:
    with pytest.raises(BindRefused):
        GatewayApp(make_settings(tmp_path), make_options(host="0.0.0.0"))


@pytest.mark.parametrize(
    ("env", "argv", "needle"),
    [
        ({"DUET_ENV": "development"}, ["--ws-host", "0.0.0.0"], "loopback"),
        ({"DUET_ENV": "production"}, [], "DUET_TICKET_PUBLIC_KEY"),
        (
            {"DUET_ENV": "production", "DUET_TICKET_PUBLIC_KEY": "not-a-key"},
            [],
            "DUET_TICKET_PUBLIC_KEY",
        ),
        ({"DUET_ENV": "development"}, ["--rig", "serial:/dev/no-such-tty"], "serial"),
    ],
)
def test_cli_serve_configuration_errors_exit_2_with_one_line(
    env: dict[str, str],
    argv: list[str],
    needle: str,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.chdir(tmp_path)  # no .env, outbox under tmp
    for name in ("DUET_SECRET_KEY", "DUET_TICKET_PUBLIC_KEY", "DUET_TICKET_PUBLIC_KEY_FILE"):
        monkeypatch.delenv(name, raising=False)
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    assert main(["--ws-port", "0", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error:" in err[0] and needle in err[0], err


# --------------------------------------------------------------------- protocols
async def test_practice_run_emits_events_and_keeps_nothing(tmp_path: Path) -> None:
    """No subject, no session: a practice run, said so in the state, never in the outbox."""
    # Paced in real time with short tasks: a FAST loop floods a reader on a busy machine.
    gw = await started(GatewayApp(make_settings(tmp_path), make_options()))
    try:
        r = await open_reader(gw)
        spec = short_demo()
        for task in spec["phases"][0]["tasks"]:
            task.update(duration_s=9.0, peaks_deg=[10.0, 15.0], speed_dps=20.0)
        mark = await r.send({"type": "start_protocol", "spec": spec})
        await r.wait_for(
            lambda m: m["type"] == "event" and m["event"] == "protocol_start", after=mark
        )
        await r.wait_for(lambda m: m["type"] == "event" and m["event"] == "task_start")
        st = await r.wait_for(
            lambda m: (
                m["type"] == "state"
                and m["protocol"]["status"] == "running"
                and m["protocol"]["step"] in ("practice", "task")
            )
        )
        assert st["protocol"]["protocol"] == "quick-demo" and st["mode"] == "active-assisted"
        assert st["protocol"]["recorded"] is False and st["protocol"]["session_id"] is None
        # A second start while running is refused.
        mark2 = await r.send({"type": "start_protocol", "protocol": "quick-demo"})
        err = await r.wait_for(lambda m: m["type"] == "error", after=mark2)
        assert "already running" in err["message"]
        # Reference channels are live while a task runs.
        await r.wait_for(lambda m: m["type"] == "samples" and m["theta_ref"][-1] is not None)
        end = await r.wait_for(lambda m: m["type"] == "event" and m["event"] == "task_end")
        assert end["phase_index"] == 0
        # Scored like any task, but neither journaled nor queued for upload.
        await r.wait_for(lambda m: m["type"] == "event" and m["event"] == "score")
        st = await r.wait_for(lambda m: m["type"] == "state" and m["protocol"]["step"] != "task")
        assert st["outbox"]["count"] == 0 and gw.tasks_stored == 0
        assert not list((tmp_path / "outbox").rglob("*.parquet"))
        assert not list((tmp_path / "outbox" / "inflight").iterdir())
        mark = await r.send({"type": "stop"})
        await r.wait_for(lambda m: m["type"] == "event" and m["event"] == "stopped", after=mark)
        await until(lambda: not gw.runner.running)
        await r.close()
    finally:
        await gw.stop()


def task_metadata(body: bytes) -> dict[str, Any]:
    import io

    import pyarrow.parquet as pq

    meta: dict[str, Any] = json.loads(pq.read_schema(io.BytesIO(body)).metadata[b"duet.task"])
    return meta


class FakeBackend:
    """The backend's rig endpoints (docs/upload-protocol.md), in memory."""

    def __init__(self, assignment: dict[str, Any]) -> None:
        self.assignment = assignment
        self.statuses: list[tuple[str, str | None]] = []
        self.uploads: list[str] = []
        self.bodies: list[bytes] = []

    def handler(self, request: httpx.Request) -> httpx.Response:
        path = request.url.path
        if path.endswith("/rig/heartbeat"):
            return httpx.Response(200, json={"server_time": "now", "assignment": self.assignment})
        if m := re.search(r"/rig/sessions/([^/]+)/status$", path):
            assert m.group(1) == self.assignment["session_id"]
            body = json.loads(request.content)
            self.statuses.append((body["status"], body["reason"]))
            return httpx.Response(200, json={})
        if path.endswith("/rig/tasks"):
            sha = hashlib.sha256(request.content).hexdigest()
            assert request.headers["X-Content-SHA256"] == sha
            self.uploads.append(request.headers["Idempotency-Key"])
            self.bodies.append(request.content)
            return httpx.Response(
                200,
                json={"task_id": self.uploads[-1], "sha256": sha, "score": 70.0, "replayed": False},
            )
        return httpx.Response(404, json={"error": {"message": "no route"}})


async def test_assigned_session_applies_limits_reports_status_and_uploads(
    tmp_path: Path,
) -> None:
    fake = FakeBackend(
        {
            "session_id": SESSION_1,
            "protocol": short_demo(),
            "position_limits": {
                "theta_1_min_deg": -20.0,
                "theta_1_max_deg": 110.0,
                "theta_2_min_deg": -20.0,
                "theta_2_max_deg": 110.0,
            },
        }
    )
    client = BackendClient(
        "http://backend.test", "rig_token", transport=httpx.MockTransport(fake.handler)
    )
    settings = make_settings(tmp_path, backend_url="http://backend.test", rig_token="rig_token")
    gw = await started(
        GatewayApp(
            settings,
            make_options(loop_mode=LoopMode.FAST, heartbeat_interval_s=0.1),
            backend=client,
        )
    )
    try:
        assert gw.sync is not None
        await until(lambda: gw.sync is not None and gw.sync.assignment is not None)
        r = await open_reader(gw)
        mark = await r.send(
            {"type": "start_protocol", "protocol": "quick-demo", "session_id": "wrong"}
        )
        err = await r.wait_for(lambda m: m["type"] == "error", after=mark)
        assert err["field"] == "session_id"
        await r.send({"type": "start_protocol", "protocol": "quick-demo", "session_id": SESSION_1})
        await until(
            lambda: math.isclose(gw.engine.supervisor.limits.theta_1_max_rad, math.radians(110.0))
        )
        await until(lambda: ("running", None) in fake.statuses)
        await r.wait_for(lambda m: m["type"] == "event" and m["event"] == "task_end")
        await until(lambda: len(fake.uploads) >= 1)  # uploaded and confirmed
        await until(lambda: not list((tmp_path / "outbox").glob("*.parquet")))
        await r.send({"type": "stop"})
        await until(lambda: bool(fake.statuses) and fake.statuses[-1][0] == "aborted")
        await until(
            lambda: math.isclose(
                gw.engine.supervisor.limits.theta_1_max_rad, gw.default_limits.theta_1_max_rad
            )
        )
        await r.close()
    finally:
        await gw.stop()


async def test_interactive_limb_input_drives_the_active_handle(tmp_path: Path) -> None:
    gw = await started(GatewayApp(make_settings(tmp_path), make_options(interactive=True)))
    try:
        r = await open_reader(gw)
        mark = await r.send({"type": "limb_input", "position_deg": 5.0, "side": 2})
        err = await r.wait_for(lambda m: m["type"] == "error", after=mark)
        assert err["field"] == "side"  # left-to-right: side 1 is active

        async def moved_to(target: float) -> None:
            await r.send({"type": "limb_input", "position_deg": target})
            await r.wait_for(
                lambda m: m["type"] == "samples" and abs(m["theta_1"][-1] - target) < 3.0
            )

        await moved_to(20.0)
        await moved_to(10.0)
        assert gw.engine.fault is None
        await r.close()
    finally:
        await gw.stop()


# -------------------------------------------------------------------------- CLI
def spawn_cli_gateway(tmp_path: Path) -> subprocess.Popen[str]:
    """``python -m gateway`` on the simulator, a free port, development mode, stderr piped."""
    env = {
        **os.environ,
        "DUET_ENV": "development",
        "DUET_GATEWAY_OUTBOX": str(tmp_path / "ob"),
        "PYTHONPATH": str(REPO),
    }
    env.pop("DUET_BACKEND_URL", None)
    return subprocess.Popen(
        [sys.executable, "-m", "gateway", "--rig", "sim", "--ws-port", "0", "--no-realtime"],
        cwd=tmp_path,
        env=env,
        stderr=subprocess.PIPE,
        text=True,
    )


def test_cli_serves_and_stops_cleanly_on_sigterm(tmp_path: Path) -> None:
    proc = spawn_cli_gateway(tmp_path)
    try:
        assert proc.stderr is not None
        port = None
        lines = []
        for line in proc.stderr:
            lines.append(line)
            if m := re.search(r"ws://127\.0\.0\.1:(\d+)/ws", line):
                port = int(m.group(1))
                break
        assert port, "".join(lines)

        async def talk() -> dict[str, Any]:
            r = Reader(await connect(f"ws://127.0.0.1:{port}/ws"))
            hello = await r.wait_for(lambda m: m["type"] == "hello")
            await r.wait_for(lambda m: m["type"] == "samples")
            proc.send_signal(signal.SIGTERM)
            await r.task  # the server closes us (1001 going away)
            return hello

        hello = asyncio.run(talk())
        assert hello["rig"] == "sim"
        assert proc.wait(timeout=30) == 0
        rest = proc.stderr.read()
        assert "uploads off" in "".join(lines) and "gateway stopped" in rest
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


async def test_stop_leaves_the_rig_safe_and_finalized(tmp_path: Path) -> None:
    from gateway.engine import DriveMode, SetDriveMode
    from gateway.loop.ring import FLAG_RELAY
    from gateway.rig.base import RigState

    gw = await started(GatewayApp(make_settings(tmp_path), make_options()))
    r = await open_reader(gw)
    gw.engine.submit(SetDriveMode(DriveMode.COUPLED))
    await until(lambda: bool((latest := gw.engine.ring.latest()) and latest.flags & FLAG_RELAY))
    await gw.stop()
    await r.task  # closed by the server (going away)
    assert r.ws.close_code == 1001
    assert not gw.engine.running and gw.engine.rig.state is RigState.FINALIZED
    applied = gw.engine.rig.applied  # type: ignore[attr-defined]
    assert not applied.relay_closed and not applied.bridge_enabled


async def test_losing_the_last_viewer_mid_task_frees_the_handles_and_pauses(
    tmp_path: Path,
) -> None:
    from websockets.asyncio.client import connect

    from gateway.loop.ring import FLAG_RELAY
    from tests.gateway.stream.test_ws_server import Reader, make_options, make_settings, until

    fake = FakeBackend(
        {
            "session_id": SESSION_2,
            "protocol": short_demo(),
            "position_limits": {
                "theta_1_min_deg": -20.0,
                "theta_1_max_deg": 110.0,
                "theta_2_min_deg": -20.0,
                "theta_2_max_deg": 110.0,
            },
        }
    )
    client = BackendClient(
        "http://backend.test", "rig_token", transport=httpx.MockTransport(fake.handler)
    )
    settings = make_settings(tmp_path, backend_url="http://backend.test", rig_token="rig_token")
    app = GatewayApp(settings, make_options(heartbeat_interval_s=0.1), backend=client)
    await app.start()
    try:
        await until(lambda: app.sync is not None and app.sync.assignment is not None)
        reader = Reader(await connect(f"ws://127.0.0.1:{app.port}/ws"))
        await reader.send({"type": "start_protocol", "session_id": SESSION_2})
        await until(lambda: app.engine.task_running)
        await reader.close()  # the training view goes away mid-task
        await until(lambda: app.runner.status.status == "paused")
        await until(lambda: not app.engine.task_running)
        await asyncio.sleep(0.1)
        latest = app.engine.ring.latest()
        assert latest is not None and not latest.flags & FLAG_RELAY  # handles free
        # The attempt cut short is kept (outbox), marked, and uploaded.
        await until(lambda: len(fake.bodies) == 1)
        meta = task_metadata(fake.bodies[0])
        assert meta["session_id"] == SESSION_2 and meta["status"] == "aborted"
        assert "paused" in meta["fault_reason"]
    finally:
        await app.stop()
