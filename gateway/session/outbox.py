"""The gateway's on-disk outbox: every finished task waits here until the backend has it.

Each task is two files: ``<task_id>.parquet`` (the upload body, written
atomically: temp file, fsync, rename) and ``<task_id>.json`` (checksum, when
queued, upload attempts, last error). The local copy is deleted only after
the backend echoes the same SHA-256. A task the backend refuses for good
(409/422/404) moves to ``rejected/`` with the reason: kept for a human, never
dropped.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Outbox", "OutboxEntry", "OutboxStatus"]


@dataclass(frozen=True)
class OutboxEntry:
    task_id: str
    path: Path
    sha256: str
    queued_at: float
    attempts: int

    def body(self) -> bytes:
        return self.path.read_bytes()


@dataclass(frozen=True)
class OutboxStatus:
    count: int
    oldest_age_s: float | None
    rejected: int


class Outbox:
    def __init__(self, directory: Path, clock: Callable[[], float] = time.time) -> None:
        self.directory = Path(directory)
        self.rejected_dir = self.directory / "rejected"
        self.directory.mkdir(parents=True, exist_ok=True)
        self.rejected_dir.mkdir(exist_ok=True)
        self._clock = clock
        self._clean_partials()

    def put(self, task_id: str, body: bytes) -> OutboxEntry:
        sha = hashlib.sha256(body).hexdigest()
        data_path = self.directory / f"{task_id}.parquet"
        queued_at = self._clock()
        meta = {
            "task_id": task_id,
            "sha256": sha,
            "queued_at": queued_at,
            "attempts": 0,
            "last_error": None,
        }
        _atomic_write(data_path, body)
        _atomic_write(self._meta_path(task_id), json.dumps(meta).encode())
        return OutboxEntry(task_id, data_path, sha, queued_at, 0)

    def pending(self) -> list[OutboxEntry]:
        entries = []
        for meta_path in self.directory.glob("*.json"):
            entry = self._load(meta_path)
            if entry is not None:
                entries.append(entry)
        return sorted(entries, key=lambda e: e.queued_at)

    def record_attempt(self, entry: OutboxEntry, error: str | None) -> None:
        meta = json.loads(self._meta_path(entry.task_id).read_text())
        meta["attempts"] = int(meta.get("attempts", 0)) + 1
        meta["last_error"] = error
        _atomic_write(self._meta_path(entry.task_id), json.dumps(meta).encode())

    def confirm(self, entry: OutboxEntry, echoed_sha256: str) -> bool:
        """Delete the local copy only when the backend echoed our checksum."""
        if echoed_sha256.lower() != entry.sha256:
            return False
        entry.path.unlink(missing_ok=True)
        self._meta_path(entry.task_id).unlink(missing_ok=True)
        return True

    def reject(self, entry: OutboxEntry, reason: str) -> None:
        os.replace(entry.path, self.rejected_dir / entry.path.name)
        meta = json.loads(self._meta_path(entry.task_id).read_text())
        meta["rejected_reason"] = reason
        _atomic_write(self.rejected_dir / f"{entry.task_id}.json", json.dumps(meta).encode())
        self._meta_path(entry.task_id).unlink(missing_ok=True)

    def status(self) -> OutboxStatus:
        pending = self.pending()
        oldest = None if not pending else max(0.0, self._clock() - pending[0].queued_at)
        rejected = sum(1 for _ in self.rejected_dir.glob("*.parquet"))
        return OutboxStatus(count=len(pending), oldest_age_s=oldest, rejected=rejected)

    def _meta_path(self, task_id: str) -> Path:
        return self.directory / f"{task_id}.json"

    def _load(self, meta_path: Path) -> OutboxEntry | None:
        try:
            meta = json.loads(meta_path.read_text())
        except (OSError, ValueError):
            return None
        data_path = self.directory / f"{meta.get('task_id')}.parquet"
        if not data_path.is_file():
            return None
        return OutboxEntry(
            meta["task_id"],
            data_path,
            meta["sha256"],
            float(meta["queued_at"]),
            int(meta.get("attempts", 0)),
        )

    def _clean_partials(self) -> None:
        # A crash mid-write leaves only *.tmp files: the rename never happened.
        for tmp in self.directory.glob("*.tmp"):
            tmp.unlink(missing_ok=True)
        # A crash between the two renames leaves a body without its sidecar:
        # rebuild the sidecar from the body so the task is still uploaded.
        for data_path in self.directory.glob("*.parquet"):
            if not self._meta_path(data_path.stem).exists():
                body = data_path.read_bytes()
                meta = {
                    "task_id": data_path.stem,
                    "sha256": hashlib.sha256(body).hexdigest(),
                    "queued_at": data_path.stat().st_mtime,
                    "attempts": 0,
                    "last_error": None,
                }
                _atomic_write(self._meta_path(data_path.stem), json.dumps(meta).encode())


def _atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as handle:
        handle.write(data)
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(tmp, path)
    directory = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(directory)
    finally:
        os.close(directory)
