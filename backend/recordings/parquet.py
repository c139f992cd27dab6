"""Task recordings as Parquet: parse and validate uploads, read channels, convert for export."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from contracts.recording import (
    CHANNELS,
    RECORDING_MEDIA_TYPE,
    RECORDING_METADATA_KEY,
    RECORDING_SCHEMA_VERSION,
    REQUIRED_CHANNELS,
)

__all__ = [
    "METADATA_KEY",
    "PARQUET_MEDIA_TYPE",
    "RecordingError",
    "RecordingFooter",
    "TaskRecording",
    "decode_recording",
    "export_table",
    "parse_recording",
    "read_footer",
]

PARQUET_MEDIA_TYPE = RECORDING_MEDIA_TYPE
METADATA_KEY = RECORDING_METADATA_KEY.encode()
_UNITS = {c.name: c.unit for c in CHANNELS}
_OPTIONAL_NAN_OK = {c.name for c in CHANNELS if not c.required}


class RecordingError(ValueError):
    """An upload that is not a valid task recording; ``field`` names what is wrong."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message


@dataclass(frozen=True)
class TaskRecording:
    metadata: dict[str, Any]
    columns: dict[str, np.ndarray]

    @property
    def n_samples(self) -> int:
        return len(self.columns["t_s"])


@dataclass(frozen=True)
class RecordingFooter:
    """What a recording says about itself, read from its Parquet footer alone.

    Nothing here decodes a column: a 1 MB file can claim 200 million rows, and the
    caller must be able to refuse it (``decode_recording(..., max_rows=...)``)
    before any of them is decoded.
    """

    metadata: dict[str, Any]
    num_rows: int
    column_names: tuple[str, ...]
    file: pq.ParquetFile

    @property
    def decoded_bytes(self) -> int:
        """Most memory the decoded columns may take: 8-byte numbers plus a validity bitmap."""
        return len(self.column_names) * (self.num_rows * 8 + self.num_rows // 8 + 64)


def read_footer(content: bytes) -> RecordingFooter:
    try:
        parquet = pq.ParquetFile(pa.BufferReader(content))
        schema = parquet.schema_arrow
        num_rows = parquet.metadata.num_rows
    except (pa.ArrowException, OSError) as exc:
        raise RecordingError("body", f"not a Parquet file ({exc.__class__.__name__})") from None
    raw_meta = (schema.metadata or {}).get(METADATA_KEY)
    if raw_meta is None:
        raise RecordingError("metadata", "Parquet schema metadata 'duet.task' is missing")
    try:
        metadata = json.loads(raw_meta)
    except ValueError:
        raise RecordingError("metadata", "'duet.task' is not valid JSON") from None
    if not isinstance(metadata, dict):
        raise RecordingError("metadata", "'duet.task' must be a JSON object")
    version = metadata.get("schema_version")
    if version != RECORDING_SCHEMA_VERSION:
        raise RecordingError(
            "metadata.schema_version", f"expected {RECORDING_SCHEMA_VERSION}, got {version!r}"
        )
    names = tuple(schema.names)
    missing = [name for name in REQUIRED_CHANNELS if name not in names]
    if missing:
        raise RecordingError(
            f"columns.{missing[0]}", f"required channel(s) missing: {', '.join(missing)}"
        )
    unknown = [name for name in names if name not in _UNITS]
    if unknown:
        raise RecordingError(f"columns.{unknown[0]}", "unknown channel")
    if len(set(names)) != len(names):
        raise RecordingError("columns", "a channel appears twice")
    for field in schema:
        # Fixed-width numbers only: a string or nested column could decode to any size.
        if not (pa.types.is_floating(field.type) or pa.types.is_integer(field.type)):
            raise RecordingError(f"columns.{field.name}", "must be numeric")
    if num_rows < 1:
        raise RecordingError("columns.t_s", "the recording has no samples")
    return RecordingFooter(metadata=metadata, num_rows=num_rows, column_names=names, file=parquet)


def decode_recording(footer: RecordingFooter, *, max_rows: int | None = None) -> TaskRecording:
    """Decode the columns, refusing first (from the footer) more rows than ``max_rows``."""
    if max_rows is not None and footer.num_rows > max_rows:
        raise RecordingError(
            "columns.t_s",
            f"{footer.num_rows} samples where the task allows at most {max_rows}",
        )
    try:
        table = footer.file.read()
    except (pa.ArrowException, OSError, ValueError) as exc:
        raise RecordingError(
            "body", f"unreadable Parquet data ({exc.__class__.__name__})"
        ) from None
    if table.num_rows != footer.num_rows or table.nbytes > footer.decoded_bytes:
        # The pages disagree with the footer the bound was computed from.
        raise RecordingError(
            "body",
            f"decoded {table.num_rows} rows ({table.nbytes} bytes) where the footer "
            f"declares {footer.num_rows} rows ({footer.decoded_bytes} bytes)",
        )
    columns: dict[str, np.ndarray] = {}
    for name in table.column_names:
        try:
            values = table.column(name).to_numpy(zero_copy_only=False).astype(np.float64)
        except (pa.ArrowException, ValueError, TypeError):
            raise RecordingError(f"columns.{name}", "must be numeric") from None
        finite = np.isfinite(values)
        if not finite.all() and not (name in _OPTIONAL_NAN_OK and np.isnan(values).all()):
            raise RecordingError(
                f"columns.{name}", f"{int((~finite).sum())} NaN or infinite sample(s)"
            )
        columns[name] = values
    t = columns["t_s"]
    if len(t) > 1 and not bool(np.all(np.diff(t) > 0)):
        raise RecordingError("columns.t_s", "time must be strictly increasing")
    return TaskRecording(metadata=footer.metadata, columns=columns)


def parse_recording(content: bytes, *, max_rows: int | None = None) -> TaskRecording:
    """Footer, then columns: a stored recording (already bounded at ingest) or an upload."""
    return decode_recording(read_footer(content), max_rows=max_rows)


def export_table(recording: TaskRecording) -> dict[str, np.ndarray]:
    """Export layout: the SPEC edge units (degrees, °/s), column names from contracts.recording.

    Starts with the columns `python -m training metrics` reads, then every other channel;
    optional channels the rig does not have (all NaN) are left out.
    """
    out: dict[str, np.ndarray] = {}
    for channel in CHANNELS:
        values = recording.columns.get(channel.name)
        if values is None:
            continue
        if not channel.required and np.isnan(values).all():
            continue  # channel not fitted on this rig (e.g. no torque transducers)
        out[channel.export_name or channel.name] = values * channel.export_scale
    return out


def finite_or_none(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)
