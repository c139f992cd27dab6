"""BIDS-Motion and C3D exports (issue 17 items 2 and 3), read back by independent tools.

C3D files are read with ezc3d, the BIDS dataset is checked by the BIDS validator
(npm, installed by `make setup` in tools/bids-validator) with zero errors and its
TSV/JSON parsed back; both are compared sample by sample with the stored
recording (degrees from contracts.recording's export conversions).
"""

from __future__ import annotations

import csv
import io
import json
import os
import subprocess
import zipfile
from pathlib import Path
from typing import Any

import ezc3d
import numpy as np
import pytest
from fastapi.testclient import TestClient
from sqlalchemy.orm import Session, sessionmaker

from backend.db.models import AuditEvent
from backend.recordings.parquet import parse_recording
from tests.backend.conftest import login, make_user
from tests.backend.recordings import make_task_body, upload_task
from tests.conftest import require

ROOT = Path(__file__).resolve().parents[2]
VALIDATOR = ROOT / "tools" / "bids-validator" / "node_modules" / ".bin" / "bids-validator"
SUBJECT = {
    "code": "S-INTEROP",
    "impaired_side": "left",
    "rom_left_min_deg": -10,
    "rom_left_max_deg": 90,
    "rom_right_min_deg": -5,
    "rom_right_max_deg": 100,
}


@pytest.fixture
def seeded(
    client: TestClient, therapist_headers: dict[str, str], admin_headers: dict[str, str]
) -> dict[str, Any]:
    """A subject with one session of two tasks (the second with torque transducers)."""
    rig = client.post("/api/v1/rigs", json={"name": "rig-interop"}, headers=admin_headers).json()
    rig_headers = {"Authorization": f"Bearer {rig['token']}"}
    subject = client.post("/api/v1/subjects", json=SUBJECT, headers=therapist_headers).json()
    created = client.post(
        "/api/v1/sessions",
        json={"subject_id": subject["id"], "rig_id": rig["id"], "protocol_name": "quick-demo"},
        headers=therapist_headers,
    )
    assert created.status_code == 201, created.text
    session_id = created.json()["id"]
    bodies: dict[str, bytes] = {}
    for i in range(2):
        task_id, body = make_task_body(
            session_id,
            task_index=i,
            offset_deg=0.5 * i,
            torques=i == 1,
            events=[
                {"t_s": 0.0, "kind": "task_start", "detail": {}},
                {"t_s": 1.5, "kind": "beep", "detail": {"at": "go"}},
            ],
        )
        assert upload_task(client, rig_headers, task_id, body).status_code == 200
        bodies[task_id] = body
    return {"subject": subject, "session_id": session_id, "bodies": bodies}


def _degrees(body: bytes) -> dict[str, np.ndarray]:
    """The stored recording in export units, by export name."""
    from contracts.recording import CHANNELS

    recording = parse_recording(body)
    return {
        (c.export_name or c.name): recording.columns[c.name] * c.export_scale
        for c in CHANNELS
        if c.name in recording.columns and not np.isnan(recording.columns[c.name]).all()
    }


def _audits(session_factory: sessionmaker[Session], action: str) -> list[AuditEvent]:
    with session_factory() as db:
        return list(db.query(AuditEvent).filter(AuditEvent.action == action))


# --------------------------------------------------------------------------- C3D


def test_c3d_zip_reads_back_with_ezc3d_equal_to_the_stored_recording(
    client: TestClient,
    therapist_headers: dict[str, str],
    seeded: dict[str, Any],
    session_factory: sessionmaker[Session],
    tmp_path: Path,
) -> None:
    response = client.get(
        f"/api/v1/sessions/{seeded['session_id']}/export.c3d.zip", headers=therapist_headers
    )
    assert response.status_code == 200, response.text
    archive = zipfile.ZipFile(io.BytesIO(response.content))
    names = sorted(archive.namelist())
    assert len(names) == 2 and all(n.endswith(".c3d") for n in names)
    for name in names:
        task_id = next(t for t in seeded["bodies"] if t[:8] in name)
        expected = _degrees(seeded["bodies"][task_id])
        path = tmp_path / name
        path.write_bytes(archive.read(name))
        c3d = ezc3d.c3d(str(path))
        analog = c3d["parameters"]["ANALOG"]
        assert analog["RATE"]["value"][0] == 1000.0
        labels = list(analog["LABELS"]["value"])
        units = dict(zip(labels, analog["UNITS"]["value"], strict=True))
        assert units["theta_1_deg"] == "deg" and units["omega_2_dps"] == "deg/s"
        assert ("torque_1_nm" in labels) == ("torque_1_nm" in expected)
        if "torque_1_nm" in labels:
            assert units["torque_1_nm"] == "N.m"
        data = c3d["data"]["analogs"][0]
        assert data.shape == (len(labels), len(expected["t_s"]))
        for row, label in enumerate(labels):
            # C3D stores 32-bit floats: one part in 10⁷ of the value, no more.
            np.testing.assert_allclose(data[row], expected[label], rtol=2e-7, atol=1e-9)
        events = c3d["parameters"]["EVENT"]
        assert list(events["LABELS"]["value"]) == ["task_start", "beep", "task_end"]
        seconds = events["TIMES"]["value"][1]
        assert seconds[1] == pytest.approx(1.5) and seconds[2] == pytest.approx(expected["t_s"][-1])
        assert list(c3d["parameters"]["SUBJECTS"]["NAMES"]["value"]) == [SUBJECT["code"]]
        assert list(c3d["parameters"]["DUET"]["TASK_ID"]["value"]) == [task_id]
    assert len(_audits(session_factory, "export.c3d")) == 1


def test_task_c3d_is_one_file_and_unknown_task_is_404(
    client: TestClient, therapist_headers: dict[str, str], seeded: dict[str, Any], tmp_path: Path
) -> None:
    task_id = next(iter(seeded["bodies"]))
    response = client.get(f"/api/v1/tasks/{task_id}/samples.c3d", headers=therapist_headers)
    assert response.status_code == 200, response.text
    path = tmp_path / "t.c3d"
    path.write_bytes(response.content)
    assert (
        ezc3d.c3d(str(path))["header"]["analogs"]["last_frame"]
        == len(_degrees(seeded["bodies"][task_id])["t_s"]) - 1
    )
    missing = client.get("/api/v1/tasks/nope/samples.c3d", headers=therapist_headers)
    assert missing.status_code == 404


# --------------------------------------------------------------------------- BIDS


def _validate(folder: Path) -> dict[str, Any]:
    require(VALIDATOR.exists(), f"the BIDS validator is not installed ({VALIDATOR}): make setup")
    run = subprocess.run(
        [str(VALIDATOR), "--json", str(folder)],
        capture_output=True,
        text=True,
        timeout=240,
        env={**os.environ, "NO_COLOR": "1"},
    )
    report: dict[str, Any] = json.loads(run.stdout)
    return report


def _unzip(content: bytes, folder: Path) -> Path:
    zipfile.ZipFile(io.BytesIO(content)).extractall(folder)
    return folder


def _tsv(path: Path) -> list[dict[str, str]]:
    return list(csv.DictReader(path.open(), delimiter="\t"))


def test_session_bids_dataset_validates_with_zero_errors_and_holds_the_samples(
    client: TestClient,
    therapist_headers: dict[str, str],
    seeded: dict[str, Any],
    session_factory: sessionmaker[Session],
    tmp_path: Path,
) -> None:
    response = client.get(
        f"/api/v1/sessions/{seeded['session_id']}/export.bids.zip", headers=therapist_headers
    )
    assert response.status_code == 200, response.text
    root = _unzip(response.content, tmp_path / "bids")
    report = _validate(root)
    assert report["issues"]["errors"] == [], json.dumps(report["issues"]["errors"])[:2000]
    assert report["summary"]["subjects"] == ["SINTEROP"]
    assert sorted(report["summary"]["tasks"]) == ["p0task0", "p0task1"]
    assert "motion" in report["summary"]["dataTypes"]

    assert _tsv(root / "participants.tsv") == [{"participant_id": "sub-SINTEROP"}]
    motion = root / "sub-SINTEROP" / "ses-01" / "motion"
    scans = _tsv(root / "sub-SINTEROP" / "ses-01" / "sub-SINTEROP_ses-01_scans.tsv")
    assert len(scans) == 2
    for row in scans:
        assert row["acq_time"].startswith("2026-06-01T09:00:30")
    for i, task_id in enumerate(seeded["bodies"]):
        stem = f"sub-SINTEROP_ses-01_task-p0task{i}_tracksys-duet_run-1"
        expected = _degrees(seeded["bodies"][task_id])
        channels = _tsv(motion / f"{stem}_channels.tsv")
        types = {c["name"]: (c["type"], c["units"], c["tracked_point"]) for c in channels}
        assert types["theta_1_deg"] == ("JNTANG", "deg", "left_handle")
        assert types["omega_2_dps"] == ("GYRO", "deg/s", "right_handle")
        assert ("torque_2_nm" in types) == (i == 1)
        samples = np.loadtxt(motion / f"{stem}_motion.tsv", delimiter="\t", ndmin=2)
        assert samples.shape == (len(expected["t_s"]), len(channels))
        for column, channel in enumerate(channels):
            # Shortest round-trip decimals: exactly the exported float64.
            np.testing.assert_array_equal(samples[:, column], expected[channel["name"]])
        sidecar = json.loads((motion / f"{stem}_motion.json").read_text())
        assert sidecar["SamplingFrequency"] == 1000.0
        assert sidecar["TaskName"] == f"p0task{i}"
        assert sidecar["MotionChannelCount"] == len(channels)
        events = _tsv(motion / f"{stem}_events.tsv")
        assert [e["trial_type"] for e in events] == ["task_start", "beep", "task_end"]
        assert float(events[1]["onset"]) == 1.5
    description = json.loads((root / "dataset_description.json").read_text())
    assert description["DatasetType"] == "raw" and description["BIDSVersion"].startswith("1.")
    assert len(_audits(session_factory, "export.bids")) == 1


def test_subject_without_sessions_gets_an_empty_dataset_that_says_why(
    client: TestClient, therapist_headers: dict[str, str], tmp_path: Path
) -> None:
    subject = client.post(
        "/api/v1/subjects", json={"code": "S-EMPTY"}, headers=therapist_headers
    ).json()
    response = client.get(
        f"/api/v1/subjects/{subject['id']}/export.bids.zip", headers=therapist_headers
    )
    assert response.status_code == 200, response.text
    root = _unzip(response.content, tmp_path / "empty")
    description = json.loads((root / "dataset_description.json").read_text())
    assert "S-EMPTY has no sessions" in description["GeneratedBy"][0]["Description"]
    assert "This dataset is empty" in (root / "README").read_text()
    assert _tsv(root / "participants.tsv") == []
    report = _validate(root)
    # The legacy validator's only complaint about a dataset with no data: its folder
    # heuristic (no sub-*/ folder). Every file there is, it accepts.
    assert [e["key"] for e in report["issues"]["errors"]] == ["QUICK_VALIDATION_FAILED"]


def test_subject_bids_export_numbers_sessions_like_the_session_export(
    client: TestClient, therapist_headers: dict[str, str], seeded: dict[str, Any], tmp_path: Path
) -> None:
    response = client.get(
        f"/api/v1/subjects/{seeded['subject']['id']}/export.bids.zip", headers=therapist_headers
    )
    assert response.status_code == 200, response.text
    names = zipfile.ZipFile(io.BytesIO(response.content)).namelist()
    assert sum(n.endswith("_motion.tsv") for n in names) == 2
    assert "sub-SINTEROP/sub-SINTEROP_sessions.tsv" in names


@pytest.mark.parametrize(
    "path",
    [
        "/api/v1/sessions/{session}/export.bids.zip",
        "/api/v1/sessions/{session}/export.c3d.zip",
        "/api/v1/subjects/{subject}/export.bids.zip",
    ],
)
def test_interop_exports_refuse_unknown_ids_and_non_staff(
    client: TestClient,
    therapist_headers: dict[str, str],
    seeded: dict[str, Any],
    session_factory: sessionmaker[Session],
    path: str,
) -> None:
    unknown = path.format(session="0" * 8, subject=999999)
    assert client.get(unknown, headers=therapist_headers).status_code == 404
    make_user(session_factory, "someone@example.org", "subject")
    headers = login(client, "someone@example.org")
    real = path.format(session=seeded["session_id"], subject=seeded["subject"]["id"])
    assert client.get(real, headers=headers).status_code == 403
