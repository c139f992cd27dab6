"""clinical assessments (Fugl-Meyer UE, Modified Ashworth, measures, ROM)

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-13 06:50:00
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0003"
down_revision: str | None = "0002"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


_SCORED_METRICS = (
    "session_id",
    "kind",
    "status",
    "mode",
    "direction",
    "pattern",
    "score",
    "theta_bar_deg",
    "theta_sd_deg",
    "omega_sd_dps",
    "rom_deg",
    "travel_deg",
    "efficiency_index",
)


def upgrade() -> None:
    op.create_table(
        "assessments",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("subject_id", sa.Integer(), nullable=False),
        sa.Column("assessed_on", sa.Date(), nullable=False),
        sa.Column("timepoint", sa.String(length=32), nullable=True),
        sa.Column("assessor", sa.String(length=200), nullable=False),
        sa.Column("notes", sa.Text(), nullable=True),
        sa.Column("fma_total", sa.Integer(), nullable=True),
        sa.Column("fma_items", sa.JSON(), nullable=True),
        sa.Column("ashworth", sa.JSON(), nullable=False),
        sa.Column("measures", sa.JSON(), nullable=False),
        sa.Column("rom_left_min_deg", sa.Float(), nullable=True),
        sa.Column("rom_left_max_deg", sa.Float(), nullable=True),
        sa.Column("rom_right_min_deg", sa.Float(), nullable=True),
        sa.Column("rom_right_max_deg", sa.Float(), nullable=True),
        sa.Column("created_by_id", sa.Integer(), nullable=True),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.CheckConstraint(
            "fma_total IS NULL OR (fma_total >= 0 AND fma_total <= 66)",
            name=op.f("ck_assessments_fma_total_range"),
        ),
        sa.ForeignKeyConstraint(
            ["created_by_id"],
            ["users.id"],
            name=op.f("fk_assessments_created_by_id_users"),
            ondelete="SET NULL",
        ),
        sa.ForeignKeyConstraint(
            ["subject_id"],
            ["subjects.id"],
            name=op.f("fk_assessments_subject_id_subjects"),
            ondelete="RESTRICT",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_assessments")),
    )
    with op.batch_alter_table("assessments", schema=None) as batch_op:
        batch_op.create_index(
            "ix_assessments_subject_date", ["subject_id", "assessed_on"], unique=False
        )

    # Covering index for the dashboards' per-session aggregates (bench/bench_dashboards.py).
    with op.batch_alter_table("task_attempts", schema=None) as batch_op:
        batch_op.create_index("ix_task_attempts_scored_metrics", list(_SCORED_METRICS))


def downgrade() -> None:
    with op.batch_alter_table("task_attempts", schema=None) as batch_op:
        batch_op.drop_index("ix_task_attempts_scored_metrics")
    with op.batch_alter_table("assessments", schema=None) as batch_op:
        batch_op.drop_index("ix_assessments_subject_date")
    op.drop_table("assessments")
