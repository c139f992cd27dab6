"""Serialise one finished task into the upload body: Parquet, one column per channel.

Columns are SI with the unit in each field's metadata (contracts.recording); the
task's metadata is JSON under the schema-metadata key 'duet.task'
(docs/upload-protocol.md). The metadata is checked against the contract the
backend validates on ingest (contracts.recording.TaskMetadata): :func:`encode_task`
names what is wrong so the gateway files such a task straight into the outbox's
rejected folder (kept for a human, reported with the heartbeat) instead of
uploading what the backend would refuse, or losing the run.
"""

from __future__ import annotations

import io
import json
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pydantic

from contracts.recording import (
    CHANNELS,
    RECORDING_METADATA_KEY,
    RECORDING_SCHEMA_VERSION,
    TaskMetadata,
)

__all__ = ["build_recording", "contract_problem", "encode_task"]


def build_recording(
    metadata: dict[str, Any], columns: dict[str, Any], *, validate: bool = True
) -> bytes:
    """The upload body of one task. Raises pydantic's ValidationError when the
    metadata breaks the contract (``validate=False``: tests that build what a
    faulty gateway could send)."""
    document = {"schema_version": RECORDING_SCHEMA_VERSION, **metadata}
    if validate:
        TaskMetadata.model_validate(document)
    fields = []
    arrays = []
    for channel in CHANNELS:
        if channel.name not in columns:
            continue
        fields.append(
            pa.field(channel.name, pa.float64(), metadata={b"unit": channel.unit.encode()})
        )
        arrays.append(pa.array(np.asarray(columns[channel.name], dtype=np.float64)))
    meta = json.dumps(
        document,
        sort_keys=True,
        default=_json_default,
    )
    schema = pa.schema(fields, metadata={RECORDING_METADATA_KEY.encode(): meta.encode()})
    sink = io.BytesIO()
    pq.write_table(pa.Table.from_arrays(arrays, schema=schema), sink, compression="zstd")
    return sink.getvalue()


def contract_problem(metadata: dict[str, Any]) -> str | None:
    """What in a task's metadata breaks the upload contract, in one line naming the
    fields; None when the backend would accept it."""
    try:
        TaskMetadata.model_validate({"schema_version": RECORDING_SCHEMA_VERSION, **metadata})
    except pydantic.ValidationError as exc:
        return "; ".join(
            f"{'.'.join(str(part) for part in error['loc']) or 'metadata'}: {error['msg']}"
            for error in exc.errors()
        )
    return None


def encode_task(metadata: dict[str, Any], columns: dict[str, Any]) -> tuple[bytes, str | None]:
    """The upload body of one task, always (a run is never lost), and the outbox's
    rejection reason when it breaks the contract (``Outbox.put(rejected_reason=...)``
    files such a body as rejected rather than pending)."""
    problem = contract_problem(metadata)
    reason = None if problem is None else f"gateway contract check: {problem}"
    return build_recording(metadata, columns, validate=False), reason


def _json_default(value: object) -> object:
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")
