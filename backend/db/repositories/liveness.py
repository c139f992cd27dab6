"""Queries for the heartbeat sweep: active sessions on rigs that went silent."""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import Select, or_, select
from sqlalchemy.orm import Session

from backend.db.models import Rig, TrainingSession

__all__ = ["LivenessRepository"]


class LivenessRepository:
    def __init__(self, session: Session) -> None:
        self.session = session

    @staticmethod
    def _silent(statuses: tuple[str, ...], cutoff: datetime) -> Select[TrainingSession]:
        return (
            select(TrainingSession)
            .join(Rig, Rig.id == TrainingSession.rig_id)
            .where(
                TrainingSession.status.in_(statuses),
                or_(Rig.last_seen_at.is_(None), Rig.last_seen_at < cutoff),
            )
        )

    def active_on_silent_rigs(
        self, statuses: tuple[str, ...], cutoff: datetime
    ) -> list[tuple[TrainingSession, datetime | None]]:
        """Sessions in ``statuses`` whose rig was last heard before ``cutoff`` (or never)."""
        rows = self.session.execute(
            self._silent(statuses, cutoff)
            .add_columns(Rig.last_seen_at)
            .order_by(TrainingSession.created_at, TrainingSession.id)
        )
        return [(s, seen) for s, seen in rows]

    def any_active_on_silent_rigs(self, statuses: tuple[str, ...], cutoff: datetime) -> bool:
        """Cheap read-only check, so most reads never need a write transaction."""
        found = self.session.scalar(
            self._silent(statuses, cutoff).with_only_columns(TrainingSession.id).limit(1)
        )
        return found is not None
