"""Build realistic task recordings for backend tests (a trace = reference + chosen error)."""

from __future__ import annotations

import hashlib
import math
import uuid
from datetime import UTC, datetime
from typing import Any

import numpy as np

from gateway.session.recording import build_recording
from training.reference import generate_reference
from training.schemas import TaskParameters

QUICK_TASK = TaskParameters(speed_dps=8, peaks_deg=[20, 30], duration_s=20, band_width_deg=4)


def make_task_body(
    session_id: str,
    *,
    task_id: str | None = None,
    offset_deg: float = 0.0,
    params: TaskParameters = QUICK_TASK,
    phase_index: int = 0,
    task_index: int = 0,
    attempt: int = 1,
    kind: str = "task",
    status: str = "completed",
    torques: bool = False,
    n_samples: int | None = None,
    seed: int = 0,
    **meta_overrides: Any,
) -> tuple[str, bytes]:
    task_id = task_id or str(uuid.uuid4())
    ref = generate_reference(params)
    n = len(ref) if n_samples is None else n_samples
    rng = np.random.default_rng(seed)
    offset = math.radians(offset_deg)
    theta_2 = ref.theta_ref_rad[:n] + offset
    theta_1 = theta_2 + rng.normal(0, 1e-4, n)
    omega = ref.omega_ref_rad_s[:n]
    columns: dict[str, Any] = {
        "t_s": ref.t_s[:n],
        "theta_ref_rad": ref.theta_ref_rad[:n],
        "omega_ref_rad_s": omega,
        "theta_upper_rad": ref.theta_upper_rad[:n],
        "theta_lower_rad": ref.theta_lower_rad[:n],
        "theta_1_rad": theta_1,
        "theta_2_rad": theta_2,
        "omega_1_rad_s": omega + rng.normal(0, 1e-3, n),
        "omega_2_rad_s": omega,
        "loop_current_a": 0.3 + 0.1 * np.sin(ref.t_s[:n]),
        "duty": np.full(n, 0.05),
        "e_sup_v": np.full(n, 0.6),
        "master_side": np.ones(n),
        "fault_bits": np.zeros(n),
        "lateness_s": np.zeros(n),
    }
    if torques:
        load = 0.5 + 0.5 * np.linspace(0, 1, n)
        columns["torque_2_nm"] = load
        columns["torque_1_nm"] = 1.6 * load + 0.1
    else:
        columns["torque_1_nm"] = np.full(n, np.nan)
        columns["torque_2_nm"] = np.full(n, np.nan)
    metadata: dict[str, Any] = {
        "task_id": task_id,
        "session_id": session_id,
        "phase_index": phase_index,
        "task_index": task_index,
        "attempt": attempt,
        "kind": kind,
        "status": status,
        "fault_reason": None,
        # 30 s after the FakeClock's default now, when the test's session was created.
        "started_at": datetime(2026, 6, 1, 9, 0, 30, tzinfo=UTC).isoformat(),
        "mode": "active-assisted",
        "direction": "left-to-right",
        "pattern": "bimanual",
        "measured_side": 2,
        "parameters": params.model_dump(mode="json"),
        "events": [{"t_s": 0.0, "kind": "beep", "detail": {"at": "start"}}],
        **meta_overrides,
    }
    # Not validated here: backend tests also send what a faulty gateway could.
    return task_id, build_recording(metadata, columns, validate=False)


def _varint(value: int) -> bytes:
    out = bytearray()
    while True:
        byte, value = value & 0x7F, value >> 7
        out.append(byte | (0x80 if value else 0))
        if not value:
            return bytes(out)


def claim_rows(body: bytes, rows: int) -> bytes:
    """The same recording with its Parquet footer claiming ``rows`` rows.

    The file-, row-group- and column-chunk counts in the footer (Thrift compact
    protocol: field-id delta 1, type i64, zigzag varint) are rewritten; the pages
    keep the few real rows. A 200-million-row claim in a few kB, made in
    microseconds: what the backend must refuse from the footer alone.
    """
    import io

    import pyarrow.parquet as pq

    n = pq.ParquetFile(io.BytesIO(body)).metadata.num_rows
    footer_len = int.from_bytes(body[-8:-4], "little")
    start = len(body) - 8 - footer_len
    footer = body[start:-8].replace(b"\x16" + _varint(2 * n), b"\x16" + _varint(2 * rows))
    out = body[:start] + footer + len(footer).to_bytes(4, "little") + b"PAR1"
    assert pq.ParquetFile(io.BytesIO(out)).metadata.num_rows == rows
    return out


def upload_task(
    client: Any,
    rig_headers: dict[str, str],
    task_id: str,
    body: bytes,
    checksum: str | None = None,
) -> Any:
    """POST one task the way a rig does (TestClient or httpx client): idempotency key and
    SHA-256 of the body (give ``checksum`` to send a wrong one)."""
    return client.post(
        "/api/v1/rig/tasks",
        content=body,
        headers={
            **rig_headers,
            "Idempotency-Key": task_id,
            "X-Content-SHA256": checksum or hashlib.sha256(body).hexdigest(),
            "Content-Type": "application/vnd.apache.parquet",
        },
    )
