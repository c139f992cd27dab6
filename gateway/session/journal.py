"""In-flight task journal: what a running task has recorded so far, on disk.

If the gateway dies mid-task (kill -9, power cut), the next start finds the
journal and turns it into an *aborted* task in the outbox, so the attempt is
stored exactly once and marked, never lost. While the task runs the runner
appends the new rows about twice a second (raw float64, one column order per
file); at the end of the task the journal is deleted, after the finished task
is safely in the outbox.
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["JOURNAL_COLUMNS", "TaskJournal"]

log = logging.getLogger("gateway.journal")

#: Ring columns kept (what ring_to_channels needs), in file order.
JOURNAL_COLUMNS: tuple[str, ...] = (
    "tick",
    "theta_ref_rad",
    "omega_ref_rad_s",
    "theta_upper_rad",
    "theta_lower_rad",
    "theta_1_rad",
    "theta_2_rad",
    "omega_1_rad_s",
    "omega_2_rad_s",
    "current_a",
    "duty",
    "e_sup_v",
    "torque_1_nm",
    "torque_2_nm",
    "master",
    "fault_code",
    "lateness_s",
)


class TaskJournal:
    def __init__(self, directory: Path) -> None:
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self._handles: dict[str, Any] = {}

    def begin(self, task_id: str, metadata: dict[str, Any]) -> None:
        meta_path = self.directory / f"{task_id}.json"
        tmp = meta_path.with_name(meta_path.name + ".tmp")
        tmp.write_text(json.dumps(metadata, default=str))
        os.replace(tmp, meta_path)
        self._handles[task_id] = open(self.directory / f"{task_id}.rows", "ab")  # noqa: SIM115

    def append(self, task_id: str, columns: dict[str, np.ndarray]) -> None:
        handle = self._handles.get(task_id)
        if handle is None or not columns or not len(columns["tick"]):
            return
        block = np.column_stack([np.asarray(columns[c], dtype=np.float64) for c in JOURNAL_COLUMNS])
        handle.write(block.tobytes())
        handle.flush()
        os.fsync(handle.fileno())

    def discard(self, task_id: str) -> None:
        handle = self._handles.pop(task_id, None)
        if handle is not None:
            handle.close()
        for suffix in (".rows", ".json"):
            (self.directory / f"{task_id}{suffix}").unlink(missing_ok=True)

    def recover(self, finish: Callable[[dict[str, Any], dict[str, np.ndarray]], None]) -> list[str]:
        """Hand every journal left by a crash to ``finish(metadata, ring_columns)``."""
        recovered = []
        for meta_path in sorted(self.directory.glob("*.json")):
            task_id = meta_path.stem
            try:
                metadata = json.loads(meta_path.read_text())
            except ValueError:
                log.error("unreadable journal metadata %s left in place", meta_path)
                continue
            rows_path = self.directory / f"{task_id}.rows"
            raw = rows_path.read_bytes() if rows_path.exists() else b""
            width = len(JOURNAL_COLUMNS) * 8
            raw = raw[: len(raw) - len(raw) % width]  # a torn last row is dropped
            data = np.frombuffer(raw, dtype=np.float64).reshape(-1, len(JOURNAL_COLUMNS))
            columns = {name: data[:, i].copy() for i, name in enumerate(JOURNAL_COLUMNS)}
            finish(metadata, columns)
            self.discard(task_id)
            recovered.append(task_id)
            log.warning(
                "recovered task %s cut short by a gateway stop (%d samples)", task_id, len(data)
            )
        return recovered
