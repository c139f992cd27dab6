"""Exports: task samples (CSV, Parquet, MATLAB), metrics tables, ZIPs with the data dictionary.

Large responses are generators: a ZIP is written entry by entry into a small
buffer that is drained after each write, so memory stays bounded by one task.

A ZIP is planned, then streamed. The plan (``session_zip_plan``,
``subject_zip_plan``) is made in the request's own read transaction: every
small entry (manifests, metrics tables) rendered from one consistent snapshot,
and each task's samples kept as a ``RecordingEntry`` (just the task id). While
the archive streams, ``zip_entries`` loads one recording at a time through a
caller-supplied loader that opens and closes its own short read transaction, so
no transaction is ever open while the stream yields (DESIGN §1: reads never
block writes; a client that stops reading holds nothing in the database).
"""

from __future__ import annotations

import io
import json
import zipfile
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq
import scipy.io
from sqlalchemy.orm import Session

from backend.db.models import Subject, TaskAdjustment, TaskAttempt, TrainingSession
from backend.db.repositories.adjustments import AdjustmentRepository
from backend.db.repositories.sessions import SessionRepository, TaskRepository
from backend.recordings.parquet import TaskRecording, export_table, parse_recording
from backend.services.assessments import assessments_json
from backend.services.csv_cells import csv_text, dict_csv_text
from backend.services.data_dictionary import (
    SESSION_COLUMNS,
    TASK_COLUMNS,
    data_dictionary_markdown,
)
from backend.services.sessions import get_session
from backend.services.subjects import get_subject
from contracts.recording import CHANNELS
from training import catalogue
from training.adjustment import AdjustmentRecord
from training.adjustment_table import ADJUSTMENT_COLUMNS, adjustment_row

__all__ = [
    "ZIP_COMPRESSLEVEL",
    "MetricsTable",
    "RecordingEntry",
    "ZipPlan",
    "adjustments_csv",
    "downsample_columns",
    "metrics_csv",
    "metrics_mat",
    "metrics_parquet",
    "metrics_rows",
    "metrics_table",
    "samples_csv_chunks",
    "samples_mat",
    "samples_parquet",
    "session_metrics_table",
    "session_zip_plan",
    "stream_zip",
    "subject_metrics_table",
    "subject_zip_plan",
    "zip_entries",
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
    # Every column is float64 (Arrow writes numbers only); the header is text, so it takes
    # the same cell rule as every other CSV (backend/services/csv_cells.py).
    yield csv_text(list(columns), []).encode()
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


def metrics_rows(
    tasks: Iterable[TaskAttempt], sessions: Mapping[str, TrainingSession] | None = None
) -> list[dict[str, Any]]:
    """One row per task attempt; with ``sessions`` (a subject's table, by session id, in the
    subject's order) each row also names its session's number and date."""
    numbers = {sid: i for i, sid in enumerate(sessions or {}, start=1)}
    rows = []
    for task in tasks:
        params = task.parameters
        row: dict[str, Any] = {}
        if sessions is not None:
            owner = sessions[task.session_id]
            row["session_number"] = numbers[task.session_id]
            row["session_date"] = (owner.started_at or owner.created_at).isoformat()
        row |= {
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
            "peak_scale": task.difficulty_peak_scale,
            "peaks_deg": ";".join(f"{p:g}" for p in _peaks(params)),
            "passed": task.passed,
        }
        for spec in catalogue.METRICS:
            row[spec.key] = getattr(task, spec.key)
        row["metrics_error"] = task.metrics_error
        rows.append(row)
    return rows


def adjustments_csv(tasks: Iterable[TaskAttempt], adjustments: Mapping[str, TaskAdjustment]) -> str:
    """adjustments.csv: one row per task that has a step, in the tasks' order
    (training/adjustment_table.py defines the columns; a header only when none ran)."""
    rows = []
    for task in tasks:
        stored = adjustments.get(task.id)
        if stored is None:
            continue
        record = AdjustmentRecord.model_validate(stored.record)
        lead = {
            "session_id": task.session_id,
            "task_id": task.id,
            "phase_index": task.phase_index,
            "task_index": task.task_index,
            "attempt": task.attempt,
            "kind": task.kind,
        }
        rows.append(adjustment_row(record, lead))
    return dict_csv_text([name for name, _, _ in ADJUSTMENT_COLUMNS], rows)


def _peaks(params: dict[str, Any]) -> list[float]:
    peaks = params.get("peaks_deg") or []
    return [float(p) for p in peaks] if isinstance(peaks, list) else []


@dataclass(frozen=True)
class MetricsTable:
    """A metrics table (one row per task attempt) and its columns; rendered by the codecs below
    (CSV, Parquet, MATLAB), so the three formats and the ZIPs' metrics.csv hold the same data."""

    rows: list[dict[str, Any]]
    with_session: bool

    @property
    def columns(self) -> list[tuple[str, str]]:
        """(name, unit) of every column, in order."""
        lead = [(n, u) for n, u, _ in SESSION_COLUMNS] if self.with_session else []
        return [
            *lead,
            *((n, u) for n, u, _ in TASK_COLUMNS),
            *((m.key, m.unit) for m in catalogue.METRICS),
            ("metrics_error", "—"),
        ]


def metrics_table(
    tasks: Iterable[TaskAttempt], sessions: Mapping[str, TrainingSession] | None = None
) -> MetricsTable:
    return MetricsTable(metrics_rows(tasks, sessions), with_session=sessions is not None)


def session_metrics_table(session: Session, session_id: str) -> MetricsTable:
    """The session's metrics table (404 if the session is unknown)."""
    get_session(session, session_id)
    return metrics_table(TaskRepository(session).for_session(session_id))


def subject_metrics_table(session: Session, subject_id: int) -> tuple[Subject, MetricsTable]:
    """Every task of every session of the subject, with session number and date (404 if unknown)."""
    subject = get_subject(session, subject_id)
    sessions = SessionRepository(session).for_subject(subject_id)
    tasks = TaskRepository(session)
    by_id = {s.id: s for s in sessions}
    return subject, metrics_table((t for s in sessions for t in tasks.for_session(s.id)), by_id)


def metrics_csv(table: MetricsTable) -> str:
    """The metrics table as CSV (a missing value is an empty field; text that a spreadsheet
    would run as a formula starts with a quote: backend/services/csv_cells.py)."""
    return dict_csv_text([name for name, _ in table.columns], table.rows)


#: Arrow types of the metrics table's non-float columns (the rest are float64).
_INT_COLUMNS = frozenset(
    {"session_number", "phase_index", "task_index", "attempt", "measured_side", "sample_count"}
)
_BOOL_COLUMNS = frozenset({"passed"})
_STRING_COLUMNS = frozenset(
    {
        "session_date",
        "session_id",
        "task_id",
        "kind",
        "status",
        "fault_reason",
        "mode",
        "direction",
        "pattern",
        "started_at",
        "peaks_deg",
        "metrics_error",
    }
)


def _arrow_type(name: str) -> pa.DataType:
    if name in _INT_COLUMNS:
        return pa.int64()
    if name in _BOOL_COLUMNS:
        return pa.bool_()
    if name in _STRING_COLUMNS:
        return pa.string()
    return pa.float64()


def metrics_parquet(table: MetricsTable) -> bytes:
    """The metrics table as Parquet: typed columns, each field's unit in its metadata,
    a missing value is null."""
    fields = [
        pa.field(name, _arrow_type(name), metadata={b"unit": unit.encode()})
        for name, unit in table.columns
    ]
    schema = pa.schema(fields, metadata={b"duet.table": b"metrics"})
    arrays = [pa.array([row.get(f.name) for row in table.rows], type=f.type) for f in fields]
    sink = io.BytesIO()
    pq.write_table(pa.Table.from_arrays(arrays, schema=schema), sink, compression="zstd")
    return sink.getvalue()


def metrics_mat(table: MetricsTable) -> bytes:
    """The metrics table as a MATLAB file: one column vector per column (numbers as double,
    a missing number NaN, passed as 1/0/NaN; text as a cell array of char), plus
    ``column_names`` and ``units`` (cell arrays, in column order)."""
    out: dict[str, Any] = {}
    for name, _ in table.columns:
        values = [row.get(name) for row in table.rows]
        if name in _STRING_COLUMNS:
            out[name] = np.array(["" if v is None else str(v) for v in values], dtype=object)
        else:
            out[name] = np.array(
                [np.nan if v is None else float(v) for v in values], dtype=np.float64
            )
    out["column_names"] = np.array([name for name, _ in table.columns], dtype=object)
    out["units"] = np.array([unit for _, unit in table.columns], dtype=object)
    sink = io.BytesIO()
    scipy.io.savemat(sink, out, do_compression=True, oned_as="column")
    return sink.getvalue()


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


#: Deflate level of ZIP exports. Level 1 deflates these CSVs 4× faster than zlib's
#: default 6 for a 13 % larger archive (a 20 s task: 0.88 vs 0.78 MB): the backend's CPU is
#: shared with the dashboards and the rigs' uploads, so an export should not hog it.
ZIP_COMPRESSLEVEL = 1


def stream_zip(entries: Iterable[tuple[str, Iterable[bytes] | bytes]]) -> Iterator[bytes]:
    """ZIP the (name, content) entries lazily; content may be bytes or an iterator of chunks."""
    sink = _Drain()
    with zipfile.ZipFile(
        sink, mode="w", compression=zipfile.ZIP_DEFLATED, compresslevel=ZIP_COMPRESSLEVEL
    ) as archive:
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


# --------------------------------------------------------------------------- ZIP plans


@dataclass(frozen=True)
class RecordingEntry:
    """A task's samples CSV in a ZIP: only the id is planned; its recording is read in turn."""

    name: str
    task_id: str


ZipPlan = list[tuple[str, bytes] | RecordingEntry]
_SUBJECT_FIELDS = (
    "code",
    "year_of_birth",
    "sex",
    "height_cm",
    "weight_kg",
    "dominant_hand",
    "impaired_side",
    "diagnosis",
    "group_label",
    "rom_left_min_deg",
    "rom_left_max_deg",
    "rom_right_min_deg",
    "rom_right_max_deg",
)


def _task_entries(prefix: str, tasks: Iterable[TaskAttempt]) -> list[RecordingEntry]:
    return [
        RecordingEntry(
            f"{prefix}phase{t.phase_index}-{t.kind}{t.task_index}-attempt{t.attempt}-{t.id[:8]}.csv",
            t.id,
        )
        for t in tasks
    ]


def _session_plan(
    training_session: TrainingSession,
    subject: Subject,
    tasks: list[TaskAttempt],
    prefix: str,
    adjustments: Mapping[str, TaskAdjustment],
) -> ZipPlan:
    return [
        (f"{prefix}session.json", session_manifest(subject, training_session)),
        (f"{prefix}metrics.csv", metrics_csv(metrics_table(tasks)).encode()),
        (f"{prefix}adjustments.csv", adjustments_csv(tasks, adjustments).encode()),
        *_task_entries(f"{prefix}tasks/", tasks),
    ]


def session_zip_plan(session: Session, session_id: str) -> ZipPlan:
    """Everything in a session's ZIP, from the caller's transaction (404 if unknown)."""
    training_session = get_session(session, session_id)
    subject = get_subject(session, training_session.subject_id)
    tasks = TaskRepository(session).for_session(session_id)
    adjustments = AdjustmentRepository(session).for_tasks([t.id for t in tasks])
    return [dictionary_entry(), *_session_plan(training_session, subject, tasks, "", adjustments)]


def subject_zip_plan(session: Session, subject_id: int) -> tuple[Subject, ZipPlan]:
    """Everything in a subject's ZIP, from the caller's transaction (404 if unknown)."""
    subject = get_subject(session, subject_id)
    sessions = SessionRepository(session).for_subject(subject_id)
    tasks = TaskRepository(session)
    by_session = {s.id: tasks.for_session(s.id) for s in sessions}
    adjustments = AdjustmentRepository(session).for_tasks(
        [t.id for ts in by_session.values() for t in ts]
    )
    plan: ZipPlan = [
        dictionary_entry(),
        (
            "subject.json",
            json.dumps({k: getattr(subject, k) for k in _SUBJECT_FIELDS}, indent=2).encode(),
        ),
        ("assessments.json", assessments_json(session, subject_id)),
        (
            "metrics.csv",
            metrics_csv(
                metrics_table(
                    (t for s in sessions for t in by_session[s.id]), {s.id: s for s in sessions}
                )
            ).encode(),
        ),
    ]
    for index, training_session in enumerate(sessions, start=1):
        prefix = f"sessions/{index:03d}-{training_session.id[:8]}/"
        plan += _session_plan(
            training_session, subject, by_session[training_session.id], prefix, adjustments
        )
    return subject, plan


def zip_entries(
    plan: ZipPlan, load_recording: Callable[[str], bytes | None]
) -> Iterator[tuple[str, Iterable[bytes] | bytes]]:
    """The plan's entries for ``stream_zip``; each recording is loaded only when its turn comes.

    ``load_recording`` must open and close its own (read-only) transaction: it is
    called between yields, and nothing may stay open while the consumer is away.
    A task whose recording is missing is left out, as before.
    """
    for entry in plan:
        if isinstance(entry, RecordingEntry):
            content = load_recording(entry.task_id)
            if content is None:
                continue
            yield entry.name, samples_csv_chunks(parse_recording(content))
        else:
            yield entry
