"""Where recordings live. The database now; an object store later behind the same interface."""

from __future__ import annotations

from typing import Protocol

from sqlalchemy.orm import Session

from backend.db.models import Recording

__all__ = ["DatabaseRecordingStore", "RecordingStore", "StoredRecording"]


class StoredRecording(Protocol):
    media_type: str
    size_bytes: int
    sha256: str


class RecordingStore(Protocol):
    def put(self, task_id: str, content: bytes, *, media_type: str, sha256: str) -> None: ...

    def get(self, task_id: str) -> bytes | None: ...


class DatabaseRecordingStore:
    """Recordings as BLOBs in the same transaction as their task row (so never half-stored)."""

    def __init__(self, session: Session) -> None:
        self.session = session

    def put(self, task_id: str, content: bytes, *, media_type: str, sha256: str) -> None:
        self.session.add(
            Recording(
                task_id=task_id,
                media_type=media_type,
                size_bytes=len(content),
                sha256=sha256,
                content=content,
            )
        )

    def get(self, task_id: str) -> bytes | None:
        recording = self.session.get(Recording, task_id)
        return None if recording is None else recording.content
