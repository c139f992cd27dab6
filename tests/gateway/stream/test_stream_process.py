"""The websocket server in its own process: shared ring, IPC frames, a child that dies.

Real processes, real sockets, real shared memory. Every wait is "until this
happens, or fail after a generous deadline"; nothing asserts on durations.
"""

from __future__ import annotations

import asyncio
import os
import signal
import socket
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from websockets.asyncio.client import connect

from gateway.app import GatewayApp
from gateway.cli import main
from gateway.loop.ring import TickRing
from gateway.stream.ipc import IpcError, encode_frame, read_frame
from tests.gateway.loop.test_loop import _rec
from tests.gateway.stream.test_ws_server import (
    DEADLINE_S,
    Reader,
    make_options,
    make_settings,
    open_reader,
    started,
    until,
)
from tests.gateway.test_app import spawn_cli_gateway

REPO = Path(__file__).resolve().parents[3]


# ------------------------------------------------------------------ shared ring
def test_another_process_reads_the_rows_this_one_writes() -> None:
    ring = TickRing(capacity=64)
    for k in range(100):  # wraps: rows 36..99 remain
        ring.write(_rec(k))
    child = textwrap.dedent(f"""
        import sys
        from gateway.loop.ring import TickRing
        ring = TickRing.attach({ring.fd}, 64)
        chunk = ring.read_since(0, settle_rows=1)
        print(ring.count, chunk.start, chunk.stop, chunk.dropped)
        print(",".join(str(int(v)) for v in chunk.columns["tick"]))
        try:
            ring.write(ring.latest())
        except TypeError:
            print("read-only")
    """)
    out = subprocess.run(
        [sys.executable, "-c", child],
        pass_fds=(ring.fd,),
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(REPO)},
        timeout=60,
        check=True,
    ).stdout.splitlines()
    count, start, stop, dropped = map(int, out[0].split())
    # The reader stays one row behind the newest and cannot write.
    assert (count, stop) == (100, 99) and start == dropped and start > 35
    assert out[1] == ",".join(str(k) for k in range(start, 99))
    assert out[2] == "read-only"


# ------------------------------------------------------------------- IPC frames
async def _frames(data: bytes) -> list[tuple[dict[str, object], bytes]]:
    reader = asyncio.StreamReader()
    reader.feed_data(data)
    reader.feed_eof()
    out = []
    while (frame := await read_frame(reader)) is not None:
        out.append(frame)
    return out


async def test_frames_round_trip_with_opaque_bodies() -> None:
    body = b'{"type":"event","message":"\\u00e9\\n"}' * 1000
    data = encode_frame("broadcast", None, body) + encode_frame("reply", {"id": 7, "error": None})
    assert await _frames(data) == [
        ({"op": "broadcast"}, body),
        ({"op": "reply", "id": 7, "error": None}, b""),
    ]


@pytest.mark.parametrize(
    ("data", "needle"),
    [
        (b"\x05\x00\x00\x00\x00\x00\x00\x00nope!", "not JSON"),
        (b"\x02\x00\x00\x00\x00\x00\x00\x00[]", "string 'op'"),
        (b"\xff\xff\xff\x7f\x00\x00\x00\x00", "out of range"),
        (encode_frame("state", None, b"x" * 10)[:-3], "inside a frame"),
        (b"\x01\x00", "prefix"),
    ],
)
async def test_bad_frames_are_refused_with_the_reason(data: bytes, needle: str) -> None:
    with pytest.raises(IpcError, match=needle):
        await _frames(data)


# -------------------------------------------------------------- child lifecycle
def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(") ")[1][0] != "Z"
    except FileNotFoundError:
        return False


async def test_a_killed_websocket_process_pauses_the_protocol_and_comes_back(
    tmp_path: Path,
) -> None:
    gw = await started(GatewayApp(make_settings(tmp_path), make_options()))
    try:
        first_pid = gw.server.pid
        assert first_pid is not None and first_pid != os.getpid()
        r = await open_reader(gw)
        await r.send({"type": "start_protocol", "protocol": "quick-demo"})
        await until(lambda: gw.engine.task_running)
        os.kill(first_pid, signal.SIGKILL)
        await r.task  # the connection is gone with the process
        # Nobody can see the target any more: the handles are freed and the protocol waits.
        await until(lambda: gw.runner.status.status == "paused")
        await until(lambda: not gw.engine.task_running)
        assert gw.engine.fault is None
        # A new process listens on the same port; a browser reconnects and streams.
        await until(lambda: gw.server.restarts == 1)
        assert gw.server.pid not in (None, first_pid)
        ticks = gw.engine.ticks
        again = Reader(await connect(f"ws://127.0.0.1:{gw.port}/ws"))
        await again.wait_for(lambda m: m["type"] == "hello")
        state = await again.wait_for(lambda m: m["type"] == "state")
        assert state["protocol"]["status"] == "paused"
        batch = await again.wait_for(lambda m: m["type"] == "samples")
        assert round(batch["t"][0] * 1000) >= ticks - 1000  # live rows, not old ones
        await again.close()
    finally:
        await gw.stop()
    assert gw.server.pid is None


def test_the_websocket_process_does_not_outlive_a_killed_gateway(tmp_path: Path) -> None:
    proc = spawn_cli_gateway(tmp_path)
    try:
        assert proc.stderr is not None
        for line in proc.stderr:
            if "gateway up" in line:
                break
        children = Path(f"/proc/{proc.pid}/task/{proc.pid}/children").read_text().split()
        assert len(children) == 1, children
        worker = int(children[0])
        assert _alive(worker)
        proc.kill()  # no chance to shut anything down
        proc.wait(timeout=30)

        async def gone() -> None:
            async with asyncio.timeout(DEADLINE_S):
                while _alive(worker):
                    await asyncio.sleep(0.05)

        asyncio.run(gone())
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_a_port_in_use_is_a_one_line_error_with_exit_2(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("DUET_ENV", "development")
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert main(["--ws-port", str(port), "--no-realtime"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"cannot listen on 127.0.0.1:{port}" in err[0], err
