"""adaptive difficulty: each task's difficulty, its adjustment, and the therapist's reset

Adaptive phases (SPEC §8, issue 16) upload with each task the difficulty it ran at
and the adaptation step computed from its metrics (training.adjustment). The task
keeps the difficulty in three columns (band width d in degrees, speed v in °/s,
peak scale, dimensionless); ``task_adjustments`` keeps the step, one row per task
that has one: its inputs (SI, as uploaded), indicators, weighted contributions,
Δk, direction, the difficulty before and after, which limit clipped it, and the
whole record as JSON with its version. ``subjects.difficulty_reset_at`` marks a
therapist's reset: sessions that started before it no longer set where the next
session starts. Existing rows keep NULL (no adaptation ran) and get no adjustment.

Revision ID: 0013
Revises: 0012
Create Date: 2026-12-18 07:00:00
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0013"
down_revision: str | None = "0012"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

_DIFFICULTY = ("difficulty_band_width_deg", "difficulty_speed_dps", "difficulty_peak_scale")
_FLOATS = (
    "band_error_rad",
    "velocity_error_rad_s",
    "input_score",
    "indicator_band_error",
    "indicator_velocity_error",
    "indicator_score_deficit",
    "contribution_band_error",
    "contribution_velocity_error",
    "contribution_score_deficit",
    "delta_k",
)
_BEFORE_AFTER = tuple(
    f"{side}_{name}"
    for side in ("before", "after")
    for name in ("band_width_deg", "speed_dps", "peak_scale")
)


def upgrade() -> None:
    # add_column only: SQLite alters in place, no table is rebuilt.
    with op.batch_alter_table("task_attempts") as batch:
        for name in _DIFFICULTY:
            batch.add_column(sa.Column(name, sa.Float(), nullable=True))
    with op.batch_alter_table("subjects") as batch:
        batch.add_column(
            sa.Column("difficulty_reset_at", sa.DateTime(timezone=True), nullable=True)
        )
    op.create_table(
        "task_adjustments",
        sa.Column("task_id", sa.String(length=36), nullable=False),
        sa.Column("record_version", sa.Integer(), nullable=False),
        *(sa.Column(name, sa.Float(), nullable=False) for name in _FLOATS),
        sa.Column("direction", sa.String(length=16), nullable=False),
        *(sa.Column(name, sa.Float(), nullable=False) for name in _BEFORE_AFTER),
        sa.Column("clipped_at", sa.JSON(), nullable=False),
        sa.Column("record", sa.JSON(), nullable=False),
        sa.CheckConstraint(
            "direction IN ('easier', 'harder', 'unchanged')",
            name=op.f("ck_task_adjustments_direction_known"),
        ),
        sa.ForeignKeyConstraint(
            ["task_id"],
            ["task_attempts.id"],
            name=op.f("fk_task_adjustments_task_id_task_attempts"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("task_id", name=op.f("pk_task_adjustments")),
    )


def downgrade() -> None:
    op.drop_table("task_adjustments")
    with op.batch_alter_table("subjects") as batch:
        batch.drop_column("difficulty_reset_at")
    with op.batch_alter_table("task_attempts") as batch:
        for name in reversed(_DIFFICULTY):
            batch.drop_column(name)
