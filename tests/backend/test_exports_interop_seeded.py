"""The C3D and BIDS-Motion exports of a session seeded the way `make run` seeds its demo:
the gateway's batch mode (`python -m gateway run-protocol --fast`, gateway.batch.run_batch)
running quick-demo on the simulator and uploading to a real backend (issue 17's "done when").
"""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import ezc3d
import httpx
import pytest

from backend.db.migrate import upgrade
from gateway.batch import run_batch
from tests.backend.test_exports_interop import _validate
from tests.live_backend import seed_rig_and_session, start_backend

pytestmark = pytest.mark.slow


async def test_batch_seeded_session_exports_valid_bids_and_readable_c3d(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'seeded.db'}"
    upgrade(url)
    token, _ = seed_rig_and_session(url)
    backend = start_backend(url)
    try:
        summary = await run_batch(
            backend.url, token, "LIVE-1", "quick-demo", seed=1, outbox_dir=tmp_path / "outbox"
        )
        assert summary["outcome"] == "finished" and summary["outbox_left"] == 0
        login = httpx.post(
            f"{backend.url}/api/v1/auth/login",
            json={"email": "t@clinic.test", "password": "a-long-password"},
        )
        login.raise_for_status()
        headers = {"Authorization": f"Bearer {login.json()['access_token']}"}
        base = f"{backend.url}/api/v1/sessions/{summary['session_id']}"
        bids = httpx.get(f"{base}/export.bids.zip", headers=headers, timeout=120)
        assert bids.status_code == 200, bids.text
        zipfile.ZipFile(io.BytesIO(bids.content)).extractall(tmp_path / "bids")
        report = _validate(tmp_path / "bids")
        assert report["issues"]["errors"] == [], str(report["issues"]["errors"])[:2000]
        assert len(report["summary"]["tasks"]) >= 3
        c3d_zip = httpx.get(f"{base}/export.c3d.zip", headers=headers, timeout=120)
        assert c3d_zip.status_code == 200, c3d_zip.text
        archive = zipfile.ZipFile(io.BytesIO(c3d_zip.content))
        assert len(archive.namelist()) == summary["uploaded"]
        for name in archive.namelist():
            path = tmp_path / name
            path.write_bytes(archive.read(name))
            c3d = ezc3d.c3d(str(path))
            assert "theta_2_deg" in list(c3d["parameters"]["ANALOG"]["LABELS"]["value"])
            assert "task_end" in list(c3d["parameters"]["EVENT"]["LABELS"]["value"])
    finally:
        backend.stop()
