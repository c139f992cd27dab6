"""`make fuzz`: schemathesis against a real server (issue 14 item 10).

Starts `python -m backend serve` on a free loopback port with a fresh SQLite database
in a temporary directory, signs in the bootstrap admin, registers a rig and seeds one
subject with a session, then runs the schemathesis CLI over /api/openapi.json with
every check (no 5xx, only documented status codes and content types, bodies that
match their schema, valid requests accepted, invalid ones rejected, ...). Bounded and
reproducible: deterministic generation (no random seed, no example database), a fixed
number of examples per operation (DUET_FUZZ_EXAMPLES), one worker. Exit status:
schemathesis's (0 only with zero failures).

    .venv/bin/python -m tests.fuzz.run [--max-examples N] [--keep] [extra st args...]
"""

from __future__ import annotations

import argparse
import json
import os
import secrets
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[2]
ADMIN_EMAIL = "fuzz-admin@duet.example"
#: Only a test server's: a long random phrase passes the password policy.
ADMIN_PASSWORD = "fuzz-" + secrets.token_urlsafe(24)
MAX_EXAMPLES = int(os.environ.get("DUET_FUZZ_EXAMPLES", "10"))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait_healthy(base: str, server: subprocess.Popen[bytes], timeout_s: float = 60) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if server.poll() is not None:
            raise SystemExit(f"fuzz: the backend exited with {server.returncode}")
        try:
            if httpx.get(f"{base}/api/v1/health", timeout=2).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.2)
    raise SystemExit("fuzz: the backend did not become healthy")


def _ok(response: httpx.Response) -> httpx.Response:
    if response.status_code >= 400:
        raise SystemExit(
            f"fuzz: seeding {response.request.url.path} failed"
            f" ({response.status_code}): {response.text}"
        )
    return response


def _seed(base: str) -> dict[str, object]:
    """Sign in; register a rig; one subject with a scheduled session."""
    client = httpx.Client(base_url=base, timeout=30)
    login = _ok(
        client.post("/api/v1/auth/login", json={"email": ADMIN_EMAIL, "password": ADMIN_PASSWORD})
    )
    token = login.json()["access_token"]
    staff = {"Authorization": f"Bearer {token}"}
    me = _ok(client.get("/api/v1/me", headers=staff))
    rig = _ok(client.post("/api/v1/rigs", json={"name": "fuzz-rig-1"}, headers=staff))
    subject = _ok(
        client.post(
            "/api/v1/subjects",
            json={
                "code": "FZ-001",
                "rom_left_min_deg": -20,
                "rom_left_max_deg": 60,
                "rom_right_min_deg": -20,
                "rom_right_max_deg": 60,
                "group_label": "A",
            },
            headers=staff,
        )
    )
    _ok(
        client.post(
            "/api/v1/sessions",
            json={
                "subject_id": subject.json()["id"],
                "rig_id": rig.json()["id"],
                "protocol_name": "quick-demo",
            },
            headers=staff,
        )
    )
    return {"token": token, "admin_id": me.json()["id"], "rig_token": rig.json()["token"]}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--max-examples", type=int, default=MAX_EXAMPLES)
    parser.add_argument("--keep", action="store_true", help="keep the temporary directory")
    args, extra = parser.parse_known_args(argv)

    work = Path(tempfile.mkdtemp(prefix="duet-fuzz-"))
    port = _free_port()
    base = f"http://127.0.0.1:{port}"
    secret_key = secrets.token_urlsafe(32)
    database_url = f"sqlite:///{work / 'duet.db'}"
    env = {
        **os.environ,
        "DUET_ENV": "test",
        "DUET_DATABASE_URL": database_url,
        "DUET_RECORDINGS_DIR": str(work / "recordings"),
        "DUET_SECRET_KEY": secret_key,
        "DUET_ADMIN_EMAIL": ADMIN_EMAIL,
        "DUET_ADMIN_PASSWORD": ADMIN_PASSWORD,
        "DUET_FRONTEND_DIST": str(work / "no-frontend"),
    }
    log = (work / "server.log").open("wb")
    server = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "backend",
            "serve",
            "--host",
            "127.0.0.1",
            "--port",
            str(port),
            "--log-level",
            "warning",
        ],
        cwd=ROOT,
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    started = time.monotonic()
    code = 1
    try:
        _wait_healthy(base, server)
        state = {
            **_seed(base),
            "base_url": base,
            "database_url": database_url,
            "secret_key": secret_key,
        }
        st_env = {
            **env,
            "DUET_FUZZ_STATE": json.dumps(state),
            "SCHEMATHESIS_HOOKS": "tests.fuzz.hooks",
            "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")])),
        }
        command = [
            str(Path(sys.executable).with_name("schemathesis")),
            "--config-file",
            str(Path(__file__).with_name("schemathesis.toml")),
            "run",
            f"{base}/api/openapi.json",
            "--checks",
            "all",
            "--max-examples",
            str(args.max_examples),
            "--generation-deterministic",
            "--workers",
            "1",
            "--request-timeout",
            "30",
            "--suppress-health-check",
            "all",
            "--no-color",
            # NUL is refused in all text (PostgreSQL cannot store it; the API description
            # says so): a rule on every string, tested in tests/backend, not generated here.
            "--generation-allow-x00",
            "false",
            "--report",
            "junit",
            "--report-dir",
            str(work / "report"),
            *extra,
        ]
        print("fuzz:", " ".join(command[1:]), flush=True)
        code = subprocess.call(command, cwd=ROOT, env=st_env)
        print(
            f"fuzz: {time.monotonic() - started:.0f} s, exit {code}; server log and report"
            f" in {work}"
            if args.keep or code
            else f"fuzz: {time.monotonic() - started:.0f} s",
            flush=True,
        )
    finally:
        server.terminate()
        try:
            server.wait(timeout=20)
        except subprocess.TimeoutExpired:
            server.kill()
        log.close()
    if code == 0 and not args.keep:
        shutil.rmtree(work, ignore_errors=True)
    return code


if __name__ == "__main__":
    raise SystemExit(main())
