"""Adaptive difficulty as people see it: a subject's history per task and per session
(SPEC §8, [MIAO] Fig. 8), and the therapist's reset."""

from __future__ import annotations

from datetime import datetime
from typing import Literal

from pydantic import BaseModel, Field

from training.difficulty import Difficulty

__all__ = ["DifficultyHistory", "DifficultyReset", "SessionDifficulty", "TaskDifficulty"]

Direction = Literal["easier", "harder", "unchanged"]


class TaskDifficulty(BaseModel):
    """One adaptive task: the difficulty it ran at, its score, and the step it gave."""

    session_id: str
    session_number: int = Field(description="The subject's session number, from 1 (oldest first)")
    task_id: str
    phase_index: int
    phase_name: str
    task_index: int
    attempt: int
    kind: Literal["practice", "task"]
    started_at: datetime
    score: float | None = Field(description="Task score, 0–100; null when it could not be scored")
    difficulty: Difficulty = Field(description="What the task ran at: d (deg), v (deg/s), s")
    delta_k: float | None = Field(
        description="Δk of the step this task's metrics gave ([MIAO] Eq. 15); null: no step"
    )
    direction: Direction | None = None
    after: Difficulty | None = Field(
        default=None, description="The difficulty the step set for the next task"
    )
    clipped_at: dict[str, str] = Field(
        default_factory=dict, description="Parameter → the limit that held it (min, max, step)"
    )


class SessionDifficulty(BaseModel):
    """One session's adaptive phase: where it started, where it ended, the mean score."""

    session_id: str
    session_number: int
    session_date: datetime = Field(description="Session start (its scheduling time if none)")
    status: str
    phase_name: str
    tasks: int = Field(description="Adaptive tasks run (every attempt)")
    mean_score: float | None = Field(description="Mean score of the phase's scored attempts")
    start: Difficulty = Field(description="The first task's difficulty")
    reached: Difficulty = Field(
        description="The difficulty the phase's last step set (the last task's if none)"
    )
    delta_k_sum: float = Field(description="Sum of the phase's Δk (> 0: eased overall)")
    direction: Direction = Field(description="Sign of delta_k_sum in words")


class DifficultyHistory(BaseModel):
    subject_id: int
    reset_at: datetime | None = Field(
        description="The therapist's last reset: sessions that started before it do not set "
        "where the next session starts"
    )
    next_start: dict[str, Difficulty] = Field(
        description="Where the next session's adaptive phases start, by phase name (before "
        "each new protocol's bounds hold them); a phase not listed starts as written"
    )
    tasks: list[TaskDifficulty]
    sessions: list[SessionDifficulty]


class DifficultyReset(BaseModel):
    subject_id: int
    reset_at: datetime
    cleared: dict[str, Difficulty] = Field(
        description="What the next session would have started from, by phase name"
    )
