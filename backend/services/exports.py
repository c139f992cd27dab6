"""Exports: task samples (CSV, Parquet, MATLAB), metrics tables, ZIPs with the data dictionary.

Large responses are generators: a ZIP is written entry by entry into a small
buffer that is drained after each write, so memory stays bounded by one task.
"""

from __future__ import annotations

import csv
import io
import json
import zipfile
from collections.abc import Iterable, Iterator
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq
import scipy.io

from backend.db.models import Subject, TaskAttempt, TrainingSession
from backend.recordings.parquet import TaskRecording, export_table
from backend.services.data_dictionary import METRIC_COLUMNS, TASK_COLUMNS, data_dictionary_markdown
from training.channels import CHANNELS

__all__ = [
    "downsample_columns",
    "metrics_csv",
    "metrics_rows",
    "samples_csv_chunks",
    "samples_mat",
    "samples_parquet",
    "stream_zip",
]

_CSV_CHUNK_ROWS = 10_000
_UNITS = {
    c.export_name or c.name: (c.unit.replace("rad", "deg") if c.export_scale != 1.0 else c.unit)
    for c in CHANNELS
}


def downsample_columns(
    recording: TaskRecording, max_points: int | None, start_s: float | None, end_s: float | None
) -> dict[str, np.ndarray]:
    columns = export_table(recording)
    t = columns["t_s"]
    lo = 0 if start_s is None else int(np.searchsorted(t, start_s, side="left"))
    hi = len(t) if end_s is None else int(np.searchsorted(t, end_s, side="right"))
    columns = {k: v[lo:hi] for k, v in columns.items()}
    n = hi - lo
    if max_points is None or n <= max_points:
        return columns
    # Min/max per bucket of the measured trace keeps peaks and excursions visible.
    buckets = max(max_points // 2, 1)
    size = n // buckets
    trimmed = size * buckets
    signal = columns["theta_2_deg"][:trimmed].reshape(buckets, size)
    offsets = np.arange(buckets) * size
    picks = np.concatenate([offsets + signal.argmin(axis=1), offsets + signal.argmax(axis=1)])
    if trimmed < n:
        picks = np.append(picks, n - 1)
    picks = np.unique(np.append(picks, [0, n - 1]))
    return {k: v[picks] for k, v in columns.items()}


def samples_csv_chunks(recording: TaskRecording) -> Iterator[bytes]:
    """The task's samples as CSV, in chunks (Arrow's C++ writer: shortest round-trip floats)."""
    columns = export_table(recording)
    names = list(columns)
    yield (",".join(names) + "\n").encode()
    table = pa.table({name: pa.array(values) for name, values in columns.items()})
    options = pacsv.WriteOptions(include_header=False, batch_size=_CSV_CHUNK_ROWS)
    for start in range(0, table.num_rows, _CSV_CHUNK_ROWS):
        buffer = io.BytesIO()
        pacsv.write_csv(table.slice(start, _CSV_CHUNK_ROWS), buffer, write_options=options)
        yield buffer.getvalue()


def samples_parquet(recording: TaskRecording) -> bytes:
    columns = export_table(recording)
    fields = [
        pa.field(name, pa.float64(), metadata={b"unit": _UNITS.get(name, "").encode()})
        for name in columns
    ]
    table = pa.Table.from_arrays(
        [pa.array(v) for v in columns.values()],
        schema=pa.schema(
            fields, metadata={b"duet.task": json.dumps(recording.metadata, sort_keys=True).encode()}
        ),
    )
    sink = io.BytesIO()
    pq.write_table(table, sink, compression="zstd")
    return sink.getvalue()


def samples_mat(recording: TaskRecording) -> bytes:
    columns = export_table(recording)
    sink = io.BytesIO()
    scipy.io.savemat(
        sink,
        {
            **columns,
            "units": np.array([f"{k}: {_UNITS.get(k, '')}" for k in columns], dtype=object),
            "task_metadata_json": json.dumps(recording.metadata, sort_keys=True),
        },
        do_compression=True,
        oned_as="column",
    )
    return sink.getvalue()


def metrics_rows(tasks: Iterable[TaskAttempt]) -> list[dict[str, Any]]:
    rows = []
    for task in tasks:
        params = task.parameters
        row: dict[str, Any] = {
            "session_id": task.session_id,
            "task_id": task.id,
            "phase_index": task.phase_index,
            "task_index": task.task_index,
            "attempt": task.attempt,
            "kind": task.kind,
            "status": task.status,
            "fault_reason": task.fault_reason,
            "mode": task.mode,
            "direction": task.direction,
            "pattern": task.pattern,
            "measured_side": task.measured_side,
            "started_at": task.started_at.isoformat(),
            "duration_s": task.duration_s,
            "sample_count": task.sample_count,
            "speed_dps": params.get("speed_dps"),
            "band_width_deg": params.get("band_width_deg"),
            "peaks_deg": ";".join(f"{p:g}" for p in _peaks(params)),
            "passed": task.passed,
        }
        for name, *_ in METRIC_COLUMNS:
            row[name] = getattr(task, name)
        row["metrics_error"] = task.metrics_error
        rows.append(row)
    return rows


def _peaks(params: dict[str, Any]) -> list[float]:
    peaks = params.get("peaks_deg") or []
    return [float(p) for p in peaks] if isinstance(peaks, list) else []


def metrics_csv(tasks: Iterable[TaskAttempt]) -> str:
    header = [c[0] for c in TASK_COLUMNS] + [m[0] for m in METRIC_COLUMNS] + ["metrics_error"]
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=header, lineterminator="\n")
    writer.writeheader()
    for row in metrics_rows(tasks):
        writer.writerow({k: ("" if v is None else v) for k, v in row.items()})
    return buffer.getvalue()


class _Drain(io.RawIOBase):
    """An unseekable sink: zipfile writes into it, the generator empties it."""

    def __init__(self) -> None:
        self.chunks: list[bytes] = []

    def writable(self) -> bool:
        return True

    def write(self, data: Any) -> int:
        self.chunks.append(bytes(data))
        return len(data)

    def take(self) -> bytes:
        out = b"".join(self.chunks)
        self.chunks.clear()
        return out


def stream_zip(entries: Iterable[tuple[str, Iterable[bytes] | bytes]]) -> Iterator[bytes]:
    """ZIP the (name, content) entries lazily; content may be bytes or an iterator of chunks."""
    sink = _Drain()
    with zipfile.ZipFile(sink, mode="w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, content in entries:
            with archive.open(name, mode="w", force_zip64=True) as member:
                chunks = [content] if isinstance(content, bytes) else content
                for chunk in chunks:
                    member.write(chunk)
                    if sum(len(c) for c in sink.chunks) > 1 << 20:
                        yield sink.take()
            yield sink.take()
    yield sink.take()


def session_manifest(subject: Subject, training_session: TrainingSession) -> bytes:
    return json.dumps(
        {
            "subject_code": subject.code,
            "session_id": training_session.id,
            "protocol_name": training_session.protocol_name,
            "protocol": training_session.protocol_spec,
            "position_limits_deg": training_session.position_limits,
            "status": training_session.status,
            "created_at": training_session.created_at.isoformat(),
            "started_at": training_session.started_at.isoformat()
            if training_session.started_at
            else None,
            "ended_at": training_session.ended_at.isoformat()
            if training_session.ended_at
            else None,
            # Sessions cut short by a silent or restarted gateway (issue 12 item 5).
            "interrupted_at": training_session.interrupted_at.isoformat()
            if training_session.interrupted_at
            else None,
            "status_reason": training_session.status_reason,
        },
        indent=2,
        sort_keys=True,
    ).encode()


def dictionary_entry() -> tuple[str, bytes]:
    return "data-dictionary.md", data_dictionary_markdown().encode()
