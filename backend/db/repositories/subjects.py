"""Queries about subject records."""

from __future__ import annotations

from sqlalchemy import func, or_, select
from sqlalchemy.orm import Session

from backend.db.models import Subject

__all__ = ["SubjectRepository"]


class SubjectRepository:
    def __init__(self, session: Session) -> None:
        self.session = session

    def get(self, subject_id: int) -> Subject | None:
        return self.session.get(Subject, subject_id)

    def by_code(self, code: str) -> Subject | None:
        return self.session.scalar(select(Subject).where(func.lower(Subject.code) == code.lower()))

    def search(
        self,
        *,
        query: str | None,
        group: str | None,
        include_archived: bool,
        offset: int,
        limit: int,
    ) -> tuple[list[Subject], int]:
        stmt = select(Subject)
        if query:
            pattern = f"%{_escape_like(query.lower())}%"
            stmt = stmt.where(
                or_(
                    func.lower(Subject.code).like(pattern, escape="\\"),
                    func.lower(Subject.group_label).like(pattern, escape="\\"),
                )
            )
        if group:
            stmt = stmt.where(Subject.group_label == group)
        if not include_archived:
            stmt = stmt.where(Subject.archived_at.is_(None))
        total = self.session.scalar(select(func.count()).select_from(stmt.subquery())) or 0
        rows = self.session.scalars(stmt.order_by(Subject.code).offset(offset).limit(limit))
        return list(rows), int(total)

    def add(self, subject: Subject) -> Subject:
        self.session.add(subject)
        self.session.flush()
        return subject


def _escape_like(text: str) -> str:
    return text.replace("\\", "\\\\").replace("%", "\\%").replace("_", "\\_")
