"""Queries about rigs, training sessions and task attempts."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from sqlalchemy import ColumnElement, Select, and_, case, func, select
from sqlalchemy.orm import Session

from backend.db.models import Rig, RigSubject, SessionPhase, Subject, TaskAttempt, TrainingSession

__all__ = [
    "SCORED_ATTEMPT",
    "RigRepository",
    "SessionRepository",
    "SessionScore",
    "TaskRepository",
    "scored_count",
    "scored_mean",
]

#: The attempts a session's scalars average over: ``TaskAttempt.scored`` (docs/metrics.md,
#: "Session score"). The session list, the session view, the report, the progress dashboard
#: and the cohorts all select through it.
SCORED_ATTEMPT: ColumnElement[bool] = TaskAttempt.scored  # type: ignore[assignment]


def scored_mean(column: Any, match: ColumnElement[bool] | None = None) -> ColumnElement[Any]:
    """The one mean of a metric over a session's scored attempts (those matching ``match``,
    when given): AVG over ``SCORED_ATTEMPT``, so an attempt without the value (too short to
    score: ``metrics_error`` says why) does not count, and no scored attempt gives NULL.
    Used per session (GROUP BY the session) by every query that reports a session mean."""
    cond = SCORED_ATTEMPT if match is None else and_(SCORED_ATTEMPT, match)
    return func.avg(case((cond, column), else_=None))


def scored_count(match: ColumnElement[bool] | None = None) -> ColumnElement[Any]:
    """How many of a session's attempts are scored (and match ``match``, when given)."""
    cond = SCORED_ATTEMPT if match is None else and_(SCORED_ATTEMPT, match)
    return func.coalesce(func.sum(case((cond, 1), else_=0)), 0)


@dataclass(frozen=True)
class SessionScore:
    """A session's task-attempt count (every 'task' attempt) and mean score (None: none scored)."""

    task_count: int
    mean_score: float | None


def _score_stats() -> Select[str, int, float | None]:
    # count: every 'task' attempt (what the therapist sees listed); mean: the one scored mean.
    return (
        select(
            TaskAttempt.session_id,
            func.count(TaskAttempt.id).label("n"),
            scored_mean(TaskAttempt.score).label("mean_score"),
        )
        .where(TaskAttempt.kind == "task")
        .group_by(TaskAttempt.session_id)
    )


def _score(n: int | None, mean: float | None) -> SessionScore:
    return SessionScore(int(n or 0), None if mean is None else float(mean))


class RigRepository:
    def __init__(self, session: Session) -> None:
        self.session = session

    def get(self, rig_id: int) -> Rig | None:
        return self.session.get(Rig, rig_id)

    def by_name(self, name: str) -> Rig | None:
        return self.session.scalar(select(Rig).where(Rig.name == name))

    def by_token_hash(self, token_hash: str) -> Rig | None:
        """The live rig this token digest names: not retired, its token not revoked."""
        return self.session.scalar(
            select(Rig).where(
                Rig.token_hash == token_hash,
                Rig.retired_at.is_(None),
                Rig.token_revoked_at.is_(None),
            )
        )

    def assigned_subject(self, rig_id: int, subject_id: int) -> RigSubject | None:
        return self.session.get(RigSubject, (rig_id, subject_id))

    def assigned_subjects(self, rig_id: int) -> list[tuple[RigSubject, Subject]]:
        rows = self.session.execute(
            select(RigSubject, Subject)
            .join(Subject, Subject.id == RigSubject.subject_id)
            .where(RigSubject.rig_id == rig_id)
            .order_by(Subject.code)
        )
        return [(link, subject) for link, subject in rows]

    def assignment_counts(self) -> dict[int, int]:
        rows = self.session.execute(
            select(RigSubject.rig_id, func.count()).group_by(RigSubject.rig_id)
        )
        return {int(rig_id): int(n) for rig_id, n in rows}

    def assign(self, link: RigSubject) -> RigSubject:
        self.session.add(link)
        self.session.flush()
        return link

    def unassign(self, link: RigSubject) -> None:
        self.session.delete(link)
        self.session.flush()

    def list(self) -> list[Rig]:
        return list(
            self.session.scalars(select(Rig).where(Rig.retired_at.is_(None)).order_by(Rig.name))
        )

    def add(self, rig: Rig) -> Rig:
        self.session.add(rig)
        self.session.flush()
        return rig


class SessionRepository:
    def __init__(self, session: Session) -> None:
        self.session = session

    def get(self, session_id: str) -> TrainingSession | None:
        return self.session.get(TrainingSession, session_id)

    def add(self, training_session: TrainingSession, phases: list[SessionPhase]) -> None:
        # Sessions and phases are linked by a foreign key only (no ORM relationship):
        # flush the parent first so the phases' FK has its row.
        self.session.add(training_session)
        self.session.flush()
        self.session.add_all(phases)
        self.session.flush()

    def phases(self, session_id: str) -> list[SessionPhase]:
        return list(
            self.session.scalars(
                select(SessionPhase)
                .where(SessionPhase.session_id == session_id)
                .order_by(SessionPhase.phase_index)
            )
        )

    def for_subject(self, subject_id: int) -> list[TrainingSession]:
        """The subject's sessions, oldest first."""
        return list(
            self.session.scalars(
                select(TrainingSession)
                .where(TrainingSession.subject_id == subject_id)
                .order_by(TrainingSession.created_at, TrainingSession.id)
            )
        )

    def scored_for_subject(self, subject_id: int) -> list[tuple[TrainingSession, SessionScore]]:
        """The subject's sessions, oldest first, each with its ``SessionScore``."""
        stats = _score_stats().subquery()
        rows = self.session.execute(
            select(TrainingSession, stats.c.n, stats.c.mean_score)
            .outerjoin(stats, stats.c.session_id == TrainingSession.id)
            .where(TrainingSession.subject_id == subject_id)
            .order_by(TrainingSession.created_at, TrainingSession.id)
        )
        return [(s, _score(n, m)) for s, n, m in rows]

    def scores(self, session_ids: Sequence[str]) -> dict[str, SessionScore]:
        """``SessionScore`` per session id (a session without task attempts: 0 and None)."""
        rows = self.session.execute(
            _score_stats().where(TaskAttempt.session_id.in_(list(session_ids)))
        )
        found = {sid: _score(n, m) for sid, n, m in rows}
        return {sid: found.get(sid, SessionScore(0, None)) for sid in session_ids}

    def score(self, session_id: str) -> SessionScore:
        return self.scores([session_id])[session_id]

    def next_for_rig(self, rig_id: int) -> TrainingSession | None:
        """The session the rig should run: one already started, else the oldest scheduled."""
        return self.session.scalar(
            select(TrainingSession)
            .where(
                TrainingSession.rig_id == rig_id,
                TrainingSession.status.in_(("scheduled", "running", "paused")),
            )
            .order_by(
                case((TrainingSession.status == "scheduled", 1), else_=0),
                TrainingSession.created_at,
            )
            .limit(1)
        )


class TaskRepository:
    def __init__(self, session: Session) -> None:
        self.session = session

    def get(self, task_id: str) -> TaskAttempt | None:
        return self.session.get(TaskAttempt, task_id)

    def for_session(self, session_id: str) -> list[TaskAttempt]:
        return list(
            self.session.scalars(
                select(TaskAttempt)
                .where(TaskAttempt.session_id == session_id)
                .order_by(
                    TaskAttempt.phase_index,
                    TaskAttempt.started_at,
                    TaskAttempt.task_index,
                    TaskAttempt.attempt,
                )
            )
        )

    def for_subject(self, subject_id: int) -> list[TaskAttempt]:
        return list(
            self.session.scalars(
                select(TaskAttempt)
                .join(TrainingSession, TrainingSession.id == TaskAttempt.session_id)
                .where(TrainingSession.subject_id == subject_id)
                .order_by(
                    TrainingSession.created_at, TaskAttempt.phase_index, TaskAttempt.started_at
                )
            )
        )

    def same_attempt(
        self,
        session_id: str,
        *,
        phase_index: int,
        task_index: int,
        kind: str,
        attempt: int,
        started_at: datetime,
    ) -> TaskAttempt | None:
        """A stored task that is this attempt: same place in the protocol, same start
        instant (a gateway never starts two attempts at once), whatever its id."""
        return self.session.scalars(
            select(TaskAttempt)
            .where(
                TaskAttempt.session_id == session_id,
                TaskAttempt.phase_index == phase_index,
                TaskAttempt.task_index == task_index,
                TaskAttempt.kind == kind,
                TaskAttempt.attempt == attempt,
                TaskAttempt.started_at == started_at,
            )
            .limit(1)
        ).first()

    def add(self, task: TaskAttempt) -> None:
        self.session.add(task)
        self.session.flush()
