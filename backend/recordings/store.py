"""Where recordings live: a content-addressed store, with their metadata and hash in the database.

The key of a stored object is the SHA-256 of its bytes, so an object never
changes once written: a backup can copy recordings after snapshotting the
database and still be consistent, and a reader can check what it got. The
file store is the default; an object store plugs in behind the same
``RecordingStore`` protocol (``open_recording_store`` picks one from the
settings).
"""

from __future__ import annotations

import hashlib
import os
import re
import tempfile
from collections.abc import Iterator
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Protocol

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.db.models import Recording
from backend.settings import Settings

__all__ = [
    "FileRecordingStore",
    "RecordingCorrupt",
    "RecordingMissing",
    "RecordingStore",
    "RecordingStoreError",
    "TaskRecordings",
    "fsync_dir",
    "open_recording_store",
    "prune_unreferenced",
]

_SHA256 = re.compile(r"^[0-9a-f]{64}$")


class RecordingStoreError(Exception):
    """A stored recording cannot be read back as it was written."""


class RecordingMissing(RecordingStoreError):
    pass


class RecordingCorrupt(RecordingStoreError):
    pass


class RecordingStore(Protocol):
    """Immutable bytes addressed by their SHA-256 (lowercase hex)."""

    def put(self, content: bytes) -> str:
        """Store the bytes durably (idempotent) and return their SHA-256."""
        ...

    def get(self, sha256: str) -> bytes:
        """The bytes, checked against the hash; RecordingMissing / RecordingCorrupt otherwise."""
        ...

    def exists(self, sha256: str) -> bool: ...

    def delete(self, sha256: str) -> None:
        """Remove an object no row references any more (absent is fine)."""
        ...

    def hashes(self) -> Iterator[str]:
        """Every stored object's hash, in no particular order."""
        ...

    def stored_at(self, sha256: str) -> datetime:
        """When the object was written (UTC); RecordingMissing if it is not stored."""
        ...


def _checked(sha256: str) -> str:
    # The hash becomes a path: anything but 64 hex digits could walk out of the store.
    if not _SHA256.fullmatch(sha256):
        raise ValueError(f"not a SHA-256 hex digest: {sha256!r}")
    return sha256


class FileRecordingStore:
    """Files under ``root``, sharded by the first two hex digits: ``root/ab/abcd…``.

    Writes go to a temporary file in the same directory, are fsynced, then
    renamed into place (and the directory fsynced), so a crash leaves either
    the whole object or none. Nothing is created until the first write.
    """

    def __init__(self, root: Path) -> None:
        self.root = root

    def path(self, sha256: str) -> Path:
        return self.root / sha256[:2] / _checked(sha256)

    def put(self, content: bytes) -> str:
        sha256 = hashlib.sha256(content).hexdigest()
        final = self.path(sha256)
        try:
            if final.stat().st_size == len(content):
                return sha256  # same hash, same size: already stored
        except FileNotFoundError:
            pass
        final.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=final.parent, prefix=".tmp-")
        try:
            with os.fdopen(fd, "wb") as out:
                out.write(content)
                out.flush()
                os.fsync(out.fileno())
            os.replace(tmp, final)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        fsync_dir(final.parent)
        return sha256

    def get(self, sha256: str) -> bytes:
        try:
            content = self.path(sha256).read_bytes()
        except FileNotFoundError:
            raise RecordingMissing(f"recording {sha256} is not in {self.root}") from None
        actual = hashlib.sha256(content).hexdigest()
        if actual != sha256:
            raise RecordingCorrupt(f"recording {sha256} in {self.root} hashes to {actual}")
        return content

    def exists(self, sha256: str) -> bool:
        return self.path(sha256).is_file()

    def delete(self, sha256: str) -> None:
        self.path(sha256).unlink(missing_ok=True)

    def stored_at(self, sha256: str) -> datetime:
        try:
            return datetime.fromtimestamp(self.path(sha256).stat().st_mtime, UTC)
        except FileNotFoundError:
            raise RecordingMissing(f"recording {sha256} is not in {self.root}") from None

    def hashes(self) -> Iterator[str]:
        if not self.root.is_dir():
            return
        for shard in sorted(self.root.iterdir()):
            if shard.is_dir() and len(shard.name) == 2:
                for item in shard.iterdir():
                    if _SHA256.fullmatch(item.name) and item.name.startswith(shard.name):
                        yield item.name


def fsync_dir(directory: Path) -> None:
    # The rename is durable only once the directory entry is on disk too.
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def open_recording_store(settings: Settings) -> RecordingStore:
    """The store the settings select (DUET_RECORDINGS_BACKEND; only "file" is built in)."""
    if settings.recordings_backend == "file":
        return FileRecordingStore(settings.recordings_dir)
    raise ValueError(f"unknown recordings backend {settings.recordings_backend!r}")


class TaskRecordings:
    """A task's recording: its row (media type, size, hash) in the database, its bytes in a store.

    The bytes are written before the row, inside the request's transaction: a
    row never points at bytes that are not stored; a rolled-back request
    leaves at most an unreferenced object behind.
    """

    def __init__(self, session: Session, store: RecordingStore) -> None:
        self.session = session
        self.store = store

    def put(self, task_id: str, content: bytes, *, media_type: str) -> Recording:
        sha256 = self.store.put(content)
        recording = Recording(
            task_id=task_id, media_type=media_type, size_bytes=len(content), sha256=sha256
        )
        self.session.add(recording)
        return recording

    def get(self, task_id: str) -> bytes | None:
        """The task's bytes (hash-checked), or None if the task has no recording."""
        recording = self.session.get(Recording, task_id)
        return None if recording is None else self.store.get(recording.sha256)


def prune_unreferenced(
    session: Session, store: RecordingStore, *, now: datetime, min_age: timedelta
) -> list[str]:
    """Delete stored objects no recording row names, if older than ``min_age``; their hashes.

    Such objects come from uploads whose transaction rolled back, or from a
    deployment a forced restore replaced. The age matters: an upload stores its
    bytes before its row commits, so a fresh unreferenced object may be one
    that is about to be referenced. The store is listed before the rows are
    read, so a row committed meanwhile is seen.
    """
    cutoff = now - min_age
    candidates = []
    for sha256 in store.hashes():
        try:
            if store.stored_at(sha256) <= cutoff:
                candidates.append(sha256)
        except RecordingMissing:
            continue  # deleted meanwhile
    referenced = set(session.scalars(select(Recording.sha256)))
    pruned = [sha256 for sha256 in candidates if sha256 not in referenced]
    for sha256 in pruned:
        store.delete(sha256)
    return pruned
