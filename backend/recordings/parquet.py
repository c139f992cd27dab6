"""Task recordings as Parquet: parse and validate uploads, read channels, convert for export."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from training.channels import (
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
    "TaskRecording",
    "export_table",
    "parse_recording",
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


def parse_recording(content: bytes) -> TaskRecording:
    try:
        table = pq.read_table(pa.BufferReader(content))
    except (pa.ArrowException, OSError) as exc:
        raise RecordingError("body", f"not a Parquet file ({exc.__class__.__name__})") from None
    raw_meta = (table.schema.metadata or {}).get(METADATA_KEY)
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
    missing = [name for name in REQUIRED_CHANNELS if name not in table.column_names]
    if missing:
        raise RecordingError(
            f"columns.{missing[0]}", f"required channel(s) missing: {', '.join(missing)}"
        )
    unknown = [name for name in table.column_names if name not in _UNITS]
    if unknown:
        raise RecordingError(f"columns.{unknown[0]}", "unknown channel")
    if table.num_rows < 1:
        raise RecordingError("columns.t_s", "the recording has no samples")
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
    return TaskRecording(metadata=metadata, columns=columns)


def export_table(recording: TaskRecording) -> dict[str, np.ndarray]:
    """Export layout: the SPEC edge units (degrees, °/s), column names from training.channels.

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
