"""Request guard benchmark (issue 12 item 7): prints one JSON object.

The reproduction: an unauthenticated POST of a 200 MB JSON body to a protected
route (POST /api/v1/subjects) on a real uvicorn over loopback. Measured side by
side in one run, on the same app with and without backend.api.guard.RequestGuard:

- seconds until the 401 arrives, while the client streams the body as fast as the
  server takes it;
- bytes of body the server took off the socket before answering;
- the peak Python heap (tracemalloc; the server runs in this process) during it.

Usage: .venv/bin/python bench/bench_request_guard.py [--mb 200]
"""

from __future__ import annotations

import argparse
import json
import socket
import sys
import tempfile
import threading
import time
import tracemalloc
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import uvicorn  # noqa: E402

from backend.api.guard import RequestGuard  # noqa: E402
from backend.app import create_app  # noqa: E402
from backend.db.migrate import upgrade  # noqa: E402
from backend.settings import Settings  # noqa: E402
from tests.conftest import TEST_SECRET  # noqa: E402
from tests.live_backend import free_port  # noqa: E402

CHUNK = 256 * 1024


def _serve(app: Any) -> tuple[uvicorn.Server, int]:
    port = free_port()
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="error"))
    threading.Thread(target=server.run, daemon=True).start()
    while not server.started:
        time.sleep(0.05)
    return server, port


def _unauthenticated_post(port: int, total: int) -> dict[str, Any]:
    """Stream ``total`` bytes of body until the server answers; time it and count what it took."""
    head = (
        "POST /api/v1/subjects HTTP/1.1\r\nHost: 127.0.0.1\r\n"
        f"Content-Type: application/json\r\nContent-Length: {total}\r\n\r\n"
    ).encode()
    # Valid JSON (one long string), so the unguarded app reaches its 401 as in the report.
    prefix, suffix = b'{"notes": "', b'"}'
    filler = b"x" * CHUNK

    def piece(offset: int) -> bytes:
        if offset < len(prefix):
            return prefix[offset:]
        if offset >= total - len(suffix):
            return suffix[offset - (total - len(suffix)) :]
        return filler[: min(CHUNK, total - len(suffix) - offset)]

    sent = 0
    tracemalloc.start()
    start = time.perf_counter()
    with socket.create_connection(("127.0.0.1", port), timeout=120) as sock:
        sock.sendall(head)
        sock.setblocking(False)
        answer = b""
        while b"\r\n\r\n" not in answer:
            try:
                answer += sock.recv(65536)
                continue
            except BlockingIOError:
                pass
            if sent < total:
                try:
                    sent += sock.send(piece(sent))
                except (BlockingIOError, BrokenPipeError, ConnectionResetError):
                    time.sleep(0.0005)
            else:
                time.sleep(0.0005)
    elapsed = time.perf_counter() - start
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return {
        "status": int(answer.split()[1]),
        "seconds_to_answer": round(elapsed, 4),
        "body_mb_sent_before_answer": round(sent / 1e6, 1),
        "peak_python_heap_mb": round(peak / 1e6, 1),
    }


def _app(url: str, guarded: bool) -> Any:
    settings = Settings(
        env="test", database_url=url, secret_key=TEST_SECRET, recordings_dir=Path(url[10:]).parent
    )
    app = create_app(settings, bootstrap_admin=False)
    if not guarded:
        app.user_middleware = [m for m in app.user_middleware if m.cls is not RequestGuard]
    return app


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--mb", type=int, default=200)
    args = parser.parse_args()
    total = args.mb * 1024 * 1024
    out: dict[str, Any] = {"body_mb": args.mb}
    with tempfile.TemporaryDirectory(prefix="duet-bench-guard-") as tmp:
        url = f"sqlite:///{Path(tmp) / 'guard.db'}"
        upgrade(url)
        for name, guarded in (("without_guard", False), ("with_guard", True)):
            server, port = _serve(_app(url, guarded))
            try:
                _unauthenticated_post(port, 1024)  # warm up: imports, route table, threads
                out[name] = _unauthenticated_post(port, total)
            finally:
                server.should_exit = True
    before, after = out["without_guard"], out["with_guard"]
    out["time_ratio_with_over_without"] = round(
        after["seconds_to_answer"] / max(before["seconds_to_answer"], 1e-9), 4
    )
    out["goal"] = (
        "with_guard: 401 before the body is read (what was sent sits in socket buffers); "
        "peak heap independent of body_mb"
    )
    print(json.dumps(out))


if __name__ == "__main__":
    main()
