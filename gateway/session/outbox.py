"""The gateway's on-disk outbox: every finished task waits here until the backend has it.

Each task is two files: ``<task_id>.parquet`` (the upload body, written
atomically: temp file, fsync, rename) and ``<task_id>.json`` (checksum, when
queued, upload attempts, last error). The local copy is deleted only after
the backend echoes the same SHA-256. A task the backend refuses for good
(409/422/404) moves to ``rejected/`` with the reason: kept for a human, and
reported to the backend with every heartbeat (:meth:`Outbox.rejected_summary`)
so staff see it in the console. ``rejected/`` is capped by count and bytes
(gateway settings): past the cap the oldest rejected tasks are deleted, each
deletion logged and counted in ``rejected/evicted.json`` (which the heartbeat
reports too), so a misconfigured rig cannot fill its disk.

Only recorded runs (a backend session behind them) ever reach the outbox; a
practice run without a subject is not recorded at all (gateway.app).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = [
    "DEFAULT_REJECTED_MAX_BYTES",
    "DEFAULT_REJECTED_MAX_COUNT",
    "Outbox",
    "OutboxEntry",
    "OutboxStatus",
    "RejectedEntry",
    "RejectedSummary",
    "atomic_write",
]

log = logging.getLogger("gateway.outbox")

DEFAULT_REJECTED_MAX_COUNT = 200
DEFAULT_REJECTED_MAX_BYTES = 256 * 1024 * 1024
#: Evictions remembered in evicted.json (the total count is kept for ever).
_EVICTIONS_KEPT = 20


@dataclass(frozen=True)
class OutboxEntry:
    task_id: str
    path: Path
    sha256: str
    queued_at: float
    attempts: int
    session_id: str | None = None

    def body(self) -> bytes:
        return self.path.read_bytes()


@dataclass(frozen=True)
class RejectedEntry:
    """One task refused for good (by the backend, or by the gateway's own contract
    check), with the reason."""

    task_id: str
    session_id: str | None
    reason: str
    rejected_at: float  # unix time
    size_bytes: int


@dataclass(frozen=True)
class RejectedSummary:
    count: int = 0
    bytes: int = 0
    #: Rejected tasks deleted to stay under the cap, since this outbox was made.
    evicted: int = 0
    items: tuple[RejectedEntry, ...] = field(default=())  # newest first


@dataclass(frozen=True)
class OutboxStatus:
    count: int
    oldest_age_s: float | None
    rejected: int
    rejected_bytes: int = 0
    rejected_evicted: int = 0


class Outbox:
    def __init__(
        self,
        directory: Path,
        clock: Callable[[], float] = time.time,
        *,
        rejected_max_count: int = DEFAULT_REJECTED_MAX_COUNT,
        rejected_max_bytes: int = DEFAULT_REJECTED_MAX_BYTES,
    ) -> None:
        if rejected_max_count < 1 or rejected_max_bytes < 1:
            raise ValueError("rejected_max_count and rejected_max_bytes must be at least 1")
        self.directory = Path(directory)
        self.rejected_dir = self.directory / "rejected"
        self.directory.mkdir(parents=True, exist_ok=True)
        self.rejected_dir.mkdir(exist_ok=True)
        self._clock = clock
        self.rejected_max_count = rejected_max_count
        self.rejected_max_bytes = rejected_max_bytes
        # reject() runs on the event loop, status() in a worker thread.
        self._lock = threading.Lock()
        self._rejected: list[RejectedEntry] | None = None  # oldest first; None: not read yet
        self._clean_partials()
        # A cap lowered since the last run applies at once.
        with self._lock:
            self._enforce_cap()

    def put(
        self,
        task_id: str,
        body: bytes,
        session_id: str | None = None,
        *,
        rejected_reason: str | None = None,
    ) -> OutboxEntry:
        """Queue a task for upload; with ``rejected_reason`` (the gateway's own contract
        check failed) it goes straight to rejected/, never offered to the backend."""
        sha = hashlib.sha256(body).hexdigest()
        queued_at = self._clock()
        meta: dict[str, Any] = {
            "task_id": task_id,
            "session_id": session_id,
            "sha256": sha,
            "queued_at": queued_at,
            "attempts": 0,
            "last_error": None,
        }
        if rejected_reason is not None:
            # Written into rejected/ directly, so the uploader never sees it pending.
            data_path = self.rejected_dir / f"{task_id}.parquet"
            with self._lock:
                self._load_rejected()  # read before the new file appears, or it counts twice
                atomic_write(data_path, body)
                self._file_rejected(meta, rejected_reason, len(body))
            return OutboxEntry(task_id, data_path, sha, queued_at, 0, session_id)
        data_path = self.directory / f"{task_id}.parquet"
        atomic_write(data_path, body)
        atomic_write(self._meta_path(task_id), json.dumps(meta).encode())
        return OutboxEntry(task_id, data_path, sha, queued_at, 0, session_id)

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
        atomic_write(self._meta_path(entry.task_id), json.dumps(meta).encode())

    def confirm(self, entry: OutboxEntry, echoed_sha256: str) -> bool:
        """Delete the local copy only when the backend echoed our checksum."""
        if echoed_sha256.lower() != entry.sha256:
            return False
        entry.path.unlink(missing_ok=True)
        self._meta_path(entry.task_id).unlink(missing_ok=True)
        return True

    def reject(self, entry: OutboxEntry, reason: str) -> None:
        """Move a refused task to rejected/ with the backend's reason, then apply the cap."""
        with self._lock:
            size = entry.path.stat().st_size if entry.path.exists() else 0
            os.replace(entry.path, self.rejected_dir / entry.path.name)
            meta = json.loads(self._meta_path(entry.task_id).read_text())
            self._file_rejected(meta, reason, size)
            self._meta_path(entry.task_id).unlink(missing_ok=True)

    def _file_rejected(self, meta: dict[str, Any], reason: str, size: int) -> None:
        """Write a rejected task's sidecar next to its body in rejected/, count it and
        apply the cap (under the lock; the body is already there)."""
        meta |= {"rejected_reason": reason, "rejected_at": self._clock(), "size_bytes": size}
        atomic_write(self.rejected_dir / f"{meta['task_id']}.json", json.dumps(meta).encode())
        self._load_rejected().append(_rejected_entry(meta, size))
        self._enforce_cap()

    def pending_sessions(self) -> set[str]:
        """Sessions that still have a task waiting for upload."""
        return {e.session_id for e in self.pending() if e.session_id is not None}

    def rejected_summary(self, limit: int = 50) -> RejectedSummary:
        with self._lock:
            rejected = self._load_rejected()
            evicted = int(self._read_evictions().get("count", 0))
            return RejectedSummary(
                count=len(rejected),
                bytes=sum(r.size_bytes for r in rejected),
                evicted=evicted,
                items=tuple(reversed(rejected[-limit:])),
            )

    def status(self) -> OutboxStatus:
        pending = self.pending()
        oldest = None if not pending else max(0.0, self._clock() - pending[0].queued_at)
        rejected = self.rejected_summary(limit=0)
        return OutboxStatus(
            count=len(pending),
            oldest_age_s=oldest,
            rejected=rejected.count,
            rejected_bytes=rejected.bytes,
            rejected_evicted=rejected.evicted,
        )

    # ------------------------------------------------------------ rejected/
    def _load_rejected(self) -> list[RejectedEntry]:
        # Read once, then kept in step by reject() and the cap: only this
        # process writes rejected/.
        if self._rejected is None:
            found = []
            for meta_path in self.rejected_dir.glob("*.json"):
                if meta_path.name == "evicted.json":
                    continue
                data_path = meta_path.with_suffix(".parquet")
                try:
                    meta = json.loads(meta_path.read_text())
                    size = data_path.stat().st_size
                except (OSError, ValueError):
                    continue
                meta.setdefault("rejected_at", meta_path.stat().st_mtime)
                found.append(_rejected_entry(meta, size))
            found.sort(key=lambda r: (r.rejected_at, r.task_id))
            self._rejected = found
        return self._rejected

    def _enforce_cap(self) -> None:
        """Delete the oldest rejected tasks until both caps hold; log and record each."""
        rejected = self._load_rejected()
        total = sum(r.size_bytes for r in rejected)
        evicted: list[RejectedEntry] = []
        # The newest always stays, even alone above the byte cap: it is the
        # one a human is most likely to look for.
        while len(rejected) > 1 and (
            len(rejected) > self.rejected_max_count or total > self.rejected_max_bytes
        ):
            oldest = rejected.pop(0)
            total -= oldest.size_bytes
            for suffix in (".parquet", ".json"):
                (self.rejected_dir / f"{oldest.task_id}{suffix}").unlink(missing_ok=True)
            evicted.append(oldest)
            log.warning(
                "outbox/rejected over its cap (%d tasks, %d bytes): deleted the oldest, "
                "task %s of session %s (%d bytes), refused with: %s",
                self.rejected_max_count,
                self.rejected_max_bytes,
                oldest.task_id,
                oldest.session_id,
                oldest.size_bytes,
                oldest.reason,
            )
        if evicted:
            record = self._read_evictions()
            recent = list(record.get("recent", []))
            now = self._clock()
            recent.extend(
                {
                    "task_id": e.task_id,
                    "session_id": e.session_id,
                    "reason": e.reason,
                    "size_bytes": e.size_bytes,
                    "rejected_at": e.rejected_at,
                    "evicted_at": now,
                }
                for e in evicted
            )
            record = {
                "count": int(record.get("count", 0)) + len(evicted),
                "recent": recent[-_EVICTIONS_KEPT:],
            }
            atomic_write(self.rejected_dir / "evicted.json", json.dumps(record).encode())

    def _read_evictions(self) -> dict[str, Any]:
        try:
            record = json.loads((self.rejected_dir / "evicted.json").read_text())
        except (OSError, ValueError):
            return {}
        return record if isinstance(record, dict) else {}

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
            meta.get("session_id"),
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
                atomic_write(self._meta_path(data_path.stem), json.dumps(meta).encode())


def _rejected_entry(meta: dict[str, object], size: int) -> RejectedEntry:
    session_id = meta.get("session_id")
    at = meta.get("rejected_at")
    return RejectedEntry(
        task_id=str(meta.get("task_id")),
        session_id=session_id if isinstance(session_id, str) else None,
        reason=str(meta.get("rejected_reason") or "refused")[:500],
        rejected_at=float(at) if isinstance(at, (int, float)) else 0.0,
        size_bytes=size,
    )


def atomic_write(path: Path, data: bytes) -> None:
    """Write, fsync, rename, fsync the directory: after a crash the file is whole or absent."""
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
