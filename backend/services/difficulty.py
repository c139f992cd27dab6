"""Adaptive difficulty across sessions (SPEC §8, issue 16): where the next session starts,
the therapist's reset, and a subject's history. Never commits."""

from __future__ import annotations

from collections import defaultdict
from datetime import datetime
from typing import Literal

from sqlalchemy.orm import Session

from backend.db.models import TaskAdjustment, TrainingSession, User
from backend.db.repositories.adjustments import AdjustmentRepository, HistoryRow
from backend.db.repositories.sessions import SessionRepository
from backend.schemas.difficulty import (
    DifficultyHistory,
    DifficultyReset,
    SessionDifficulty,
    TaskDifficulty,
)
from backend.services import audit
from backend.services.subjects import get_subject
from training.difficulty import AdaptivePhase, Difficulty, DifficultyBounds

__all__ = ["history", "reached", "reset", "start_difficulty"]


def _after(adjustment: TaskAdjustment) -> Difficulty:
    return Difficulty(
        band_width_deg=adjustment.after_band_width_deg,
        speed_dps=adjustment.after_speed_dps,
        peak_scale=adjustment.after_peak_scale,
    )


def reached(session: Session, subject_id: int) -> dict[str, Difficulty]:
    """Per phase name, the difficulty the subject's last step reached in a completed
    session that started after the therapist's last reset (none: the protocol as written).

    A session running when the reset was made does not count: the reset is about the
    sessions after it."""
    subject = get_subject(session, subject_id)
    last = AdjustmentRepository(session).reached_by_phase(
        subject_id, started_after=subject.difficulty_reset_at
    )
    return {name: _after(adjustment) for name, adjustment in last.items()}


def _held(d: Difficulty, b: DifficultyBounds) -> Difficulty:
    # A start outside the new protocol's bounds goes to the nearest bound: the therapist's
    # bounds only ever narrow what the carried-over difficulty asks.
    return Difficulty(
        band_width_deg=min(max(d.band_width_deg, b.band_width_min_deg), b.band_width_max_deg),
        speed_dps=min(max(d.speed_dps, b.speed_min_dps), b.speed_max_dps),
        peak_scale=min(max(d.peak_scale, b.peak_scale_min), b.peak_scale_max),
    )


def start_difficulty(session: Session, training_session: TrainingSession) -> dict[str, Difficulty]:
    """For each adaptive phase of the session's protocol that ran before, by phase name:
    the difficulty it reached last time, held inside this protocol's bounds."""
    phases = training_session.protocol_spec.get("phases")
    adaptive: dict[str, AdaptivePhase] = {}
    for phase in phases if isinstance(phases, list) else []:
        if isinstance(phase, dict) and phase.get("adaptive") is not None:
            adaptive.setdefault(
                str(phase.get("name")), AdaptivePhase.model_validate(phase["adaptive"])
            )
    if not adaptive:
        return {}
    last = reached(session, training_session.subject_id)
    return {
        name: _held(last[name], settings.bounds)
        for name, settings in adaptive.items()
        if name in last
    }


def reset(session: Session, subject_id: int, actor: User, now: datetime) -> DifficultyReset:
    """The therapist's reset: the next session starts from the protocol as written."""
    subject = get_subject(session, subject_id)
    cleared = reached(session, subject_id)
    previous = subject.difficulty_reset_at
    subject.difficulty_reset_at = now
    session.flush()
    audit.record(
        session,
        actor=actor,
        action="subject.difficulty_reset",
        entity="subject",
        entity_id=subject.id,
        detail={
            "previous_reset_at": previous.isoformat() if previous else None,
            "cleared": {k: v.model_dump() for k, v in cleared.items()},
        },
    )
    return DifficultyReset(subject_id=subject.id, reset_at=now, cleared=cleared)


def _direction(value: float) -> Literal["easier", "harder", "unchanged"]:
    return "easier" if value > 0 else "harder" if value < 0 else "unchanged"


def _task(row: HistoryRow, number: int) -> TaskDifficulty:
    t, adj = row.task, row.adjustment
    assert t.difficulty_band_width_deg is not None  # the repository selects these only
    assert t.difficulty_speed_dps is not None and t.difficulty_peak_scale is not None
    return TaskDifficulty(
        session_id=t.session_id,
        session_number=number,
        task_id=t.id,
        phase_index=t.phase_index,
        phase_name=row.phase_name,
        task_index=t.task_index,
        attempt=t.attempt,
        kind=t.kind,  # the table's CHECK allows these two only
        started_at=t.started_at,
        score=t.score,
        difficulty=Difficulty(
            band_width_deg=t.difficulty_band_width_deg,
            speed_dps=t.difficulty_speed_dps,
            peak_scale=t.difficulty_peak_scale,
        ),
        delta_k=None if adj is None else adj.delta_k,
        direction=None if adj is None else adj.direction,
        after=None if adj is None else _after(adj),
        clipped_at={} if adj is None else dict(adj.clipped_at),
    )


def history(session: Session, subject_id: int) -> DifficultyHistory:
    """Every adaptive task of the subject, and per session and phase name its start,
    the difficulty it reached, Σ Δk and mean score (404 if the subject is unknown)."""
    subject = get_subject(session, subject_id)
    repo = AdjustmentRepository(session)
    numbers = {s.id: i for i, s in enumerate(_sessions(session, subject_id), start=1)}
    rows = repo.subject_history(subject_id)
    tasks = [_task(row, numbers[row.task.session_id]) for row in rows]
    groups: dict[tuple[str, str], list[tuple[HistoryRow, TaskDifficulty]]] = defaultdict(list)
    for row, task in zip(rows, tasks, strict=True):
        groups[(row.task.session_id, row.phase_name)].append((row, task))
    sessions = []
    for (_, name), members in groups.items():
        owner = members[0][0].session
        scored = [t.score for r, t in members if r.task.scored and t.score is not None]
        steps = [t for _, t in members if t.delta_k is not None]
        total = sum(t.delta_k for t in steps if t.delta_k is not None)
        sessions.append(
            SessionDifficulty(
                session_id=owner.id,
                session_number=numbers[owner.id],
                session_date=owner.started_at or owner.created_at,
                status=owner.status,
                phase_name=name,
                tasks=len(members),
                mean_score=sum(scored) / len(scored) if scored else None,
                start=members[0][1].difficulty,
                reached=(
                    steps[-1].after if steps and steps[-1].after else members[-1][1].difficulty
                ),
                delta_k_sum=total,
                direction=_direction(total),
            )
        )
    return DifficultyHistory(
        subject_id=subject.id,
        reset_at=subject.difficulty_reset_at,
        next_start=reached(session, subject_id),
        tasks=tasks,
        sessions=sessions,
    )


def _sessions(session: Session, subject_id: int) -> list[TrainingSession]:
    return SessionRepository(session).for_subject(subject_id)
