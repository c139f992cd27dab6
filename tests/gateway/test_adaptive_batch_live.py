"""Adaptive difficulty through the real parts (issue 16): the gateway's fast batch run of
the adaptive-demo protocol on the simulator uploads each task's difficulty and step to a
real backend, which stores them (its checks pass on what the gateway really sends), exports
them in the session ZIP, and `python -m training adapt` re-computes every step from that
export; the next session's assignment starts where this one got to."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import httpx
import pytest

from gateway.batch import run_batch
from gateway.session.backend_client import BackendClient
from tests.gateway.test_batch_end_to_end import fresh_db, staff_headers
from tests.live_backend import seed_rig_and_session, start_backend

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.slow
__all__ = ["fresh_db"]  # the fixture, imported for this module's tests


async def test_adaptive_batch_steps_are_stored_exported_recomputed_and_carried_over(
    fresh_db: str, tmp_path: Path
) -> None:
    token, _ = seed_rig_and_session(fresh_db)
    backend = start_backend(fresh_db)
    try:
        summary = await run_batch(
            backend.url, token, "LIVE-1", "adaptive-demo", seed=4, outbox_dir=tmp_path / "outbox"
        )
        # Every upload accepted: nothing left in the outbox, nothing rejected.
        assert summary["outcome"] == "finished" and summary["outbox_left"] == 0
        assert summary["uploaded"] == len(summary["tasks"])
        headers = staff_headers(backend.url)
        sid = summary["session_id"]
        export = httpx.get(f"{backend.url}/api/v1/sessions/{sid}/export.zip", headers=headers)
        assert export.status_code == 200
        zip_path = tmp_path / "session.zip"
        zip_path.write_bytes(export.content)
        offline = subprocess.run(
            [sys.executable, "-m", "training", "adapt", str(zip_path), "--json"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert offline.returncode == 0, offline.stdout + offline.stderr
        report = json.loads(offline.stdout)
        assert report["checked"] >= 1 and report["mismatched"] == 0

        subject_id = httpx.get(f"{backend.url}/api/v1/sessions/{sid}", headers=headers).json()[
            "subject_id"
        ]
        history = httpx.get(
            f"{backend.url}/api/v1/subjects/{subject_id}/difficulty", headers=headers
        ).json()
        steps = [t for t in history["tasks"] if t["delta_k"] is not None]
        assert len(steps) == report["checked"]
        reached = history["next_start"]["adaptive"]
        assert reached == steps[-1]["after"]
        # The next session the rig opens starts where this one got to.
        client = BackendClient(backend.url, token)
        try:
            assignment = await client.create_session("LIVE-1", "adaptive-demo")
        finally:
            await client.close()
        assert assignment["start_difficulty"] == {"adaptive": reached}
    finally:
        backend.stop()
