"""rigs, training sessions, phases, task attempts, recordings

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-13 06:09:17.216162
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0002"
down_revision: str | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:

    op.create_table(
        "rigs",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(length=64), nullable=False),
        sa.Column("token_hash", sa.String(length=64), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("last_seen_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("last_status", sa.JSON(), nullable=True),
        sa.Column("retired_at", sa.DateTime(timezone=True), nullable=True),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_rigs")),
        sa.UniqueConstraint("name", name=op.f("uq_rigs_name")),
        sa.UniqueConstraint("token_hash", name=op.f("uq_rigs_token_hash")),
    )
    op.create_table(
        "training_sessions",
        sa.Column("id", sa.String(length=36), nullable=False),
        sa.Column("subject_id", sa.Integer(), nullable=False),
        sa.Column("rig_id", sa.Integer(), nullable=False),
        sa.Column("protocol_name", sa.String(length=100), nullable=False),
        sa.Column("protocol_spec", sa.JSON(), nullable=False),
        sa.Column("position_limits", sa.JSON(), nullable=False),
        sa.Column("status", sa.String(length=16), nullable=False),
        sa.Column("created_by_id", sa.Integer(), nullable=True),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("started_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("ended_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("notes", sa.Text(), nullable=True),
        sa.CheckConstraint(
            "status IN ('scheduled', 'running', 'paused', 'completed', 'aborted')",
            name=op.f("ck_training_sessions_status_known"),
        ),
        sa.ForeignKeyConstraint(
            ["created_by_id"],
            ["users.id"],
            name=op.f("fk_training_sessions_created_by_id_users"),
            ondelete="SET NULL",
        ),
        sa.ForeignKeyConstraint(
            ["rig_id"],
            ["rigs.id"],
            name=op.f("fk_training_sessions_rig_id_rigs"),
            ondelete="RESTRICT",
        ),
        sa.ForeignKeyConstraint(
            ["subject_id"],
            ["subjects.id"],
            name=op.f("fk_training_sessions_subject_id_subjects"),
            ondelete="RESTRICT",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_training_sessions")),
    )
    with op.batch_alter_table("training_sessions", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_training_sessions_rig_id"), ["rig_id"], unique=False)
        batch_op.create_index(
            "ix_training_sessions_subject_created", ["subject_id", "created_at"], unique=False
        )

    op.create_table(
        "session_phases",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("session_id", sa.String(length=36), nullable=False),
        sa.Column("phase_index", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(length=100), nullable=False),
        sa.Column("mode", sa.String(length=32), nullable=False),
        sa.Column("direction", sa.String(length=32), nullable=False),
        sa.Column("pattern", sa.String(length=32), nullable=False),
        sa.Column("task_count", sa.Integer(), nullable=False),
        sa.ForeignKeyConstraint(
            ["session_id"],
            ["training_sessions.id"],
            name=op.f("fk_session_phases_session_id_training_sessions"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_session_phases")),
        sa.UniqueConstraint("session_id", "phase_index", name="uq_session_phases_index"),
    )
    with op.batch_alter_table("session_phases", schema=None) as batch_op:
        batch_op.create_index(
            batch_op.f("ix_session_phases_session_id"), ["session_id"], unique=False
        )

    op.create_table(
        "task_attempts",
        sa.Column("id", sa.String(length=36), nullable=False),
        sa.Column("session_id", sa.String(length=36), nullable=False),
        sa.Column("phase_index", sa.Integer(), nullable=False),
        sa.Column("task_index", sa.Integer(), nullable=False),
        sa.Column("attempt", sa.Integer(), nullable=False),
        sa.Column("kind", sa.String(length=16), nullable=False),
        sa.Column("status", sa.String(length=16), nullable=False),
        sa.Column("fault_reason", sa.Text(), nullable=True),
        sa.Column("mode", sa.String(length=32), nullable=False),
        sa.Column("direction", sa.String(length=32), nullable=False),
        sa.Column("pattern", sa.String(length=32), nullable=False),
        sa.Column("measured_side", sa.Integer(), nullable=False),
        sa.Column("parameters", sa.JSON(), nullable=False),
        sa.Column("started_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("duration_s", sa.Float(), nullable=False),
        sa.Column("sample_count", sa.Integer(), nullable=False),
        sa.Column("passed", sa.Boolean(), nullable=True),
        sa.Column("score", sa.Float(), nullable=True),
        sa.Column("theta_bar_deg", sa.Float(), nullable=True),
        sa.Column("theta_sd_deg", sa.Float(), nullable=True),
        sa.Column("omega_sd_dps", sa.Float(), nullable=True),
        sa.Column("theta_md_deg", sa.Float(), nullable=True),
        sa.Column("omega_md_dps", sa.Float(), nullable=True),
        sa.Column("theta_rms_deg", sa.Float(), nullable=True),
        sa.Column("max_gap_deg", sa.Float(), nullable=True),
        sa.Column("max_gap_dps", sa.Float(), nullable=True),
        sa.Column("rom_deg", sa.Float(), nullable=True),
        sa.Column("travel_deg", sa.Float(), nullable=True),
        sa.Column("efficiency_index", sa.Float(), nullable=True),
        sa.Column("force_sensing_coefficient", sa.Float(), nullable=True),
        sa.Column("eta_e_pct", sa.Float(), nullable=True),
        sa.Column("eta_sys_pct", sa.Float(), nullable=True),
        sa.Column("metrics_error", sa.Text(), nullable=True),
        sa.Column("events", sa.JSON(), nullable=False),
        sa.Column("body_sha256", sa.String(length=64), nullable=False),
        sa.Column("received_at", sa.DateTime(timezone=True), nullable=False),
        sa.CheckConstraint(
            "kind IN ('practice', 'task')", name=op.f("ck_task_attempts_kind_known")
        ),
        sa.CheckConstraint(
            "status IN ('completed', 'aborted')", name=op.f("ck_task_attempts_status_known")
        ),
        sa.ForeignKeyConstraint(
            ["session_id"],
            ["training_sessions.id"],
            name=op.f("fk_task_attempts_session_id_training_sessions"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_task_attempts")),
    )
    with op.batch_alter_table("task_attempts", schema=None) as batch_op:
        batch_op.create_index(
            "ix_task_attempts_session_order",
            ["session_id", "phase_index", "task_index", "attempt"],
            unique=False,
        )

    op.create_table(
        "recordings",
        sa.Column("task_id", sa.String(length=36), nullable=False),
        sa.Column("media_type", sa.String(length=64), nullable=False),
        sa.Column("size_bytes", sa.Integer(), nullable=False),
        sa.Column("sha256", sa.String(length=64), nullable=False),
        sa.Column("content", sa.LargeBinary(), nullable=False),
        sa.ForeignKeyConstraint(
            ["task_id"],
            ["task_attempts.id"],
            name=op.f("fk_recordings_task_id_task_attempts"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("task_id", name=op.f("pk_recordings")),
    )


def downgrade() -> None:

    op.drop_table("recordings")
    with op.batch_alter_table("task_attempts", schema=None) as batch_op:
        batch_op.drop_index("ix_task_attempts_session_order")

    op.drop_table("task_attempts")
    with op.batch_alter_table("session_phases", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_session_phases_session_id"))

    op.drop_table("session_phases")
    with op.batch_alter_table("training_sessions", schema=None) as batch_op:
        batch_op.drop_index("ix_training_sessions_subject_created")
        batch_op.drop_index(batch_op.f("ix_training_sessions_rig_id"))

    op.drop_table("training_sessions")
    op.drop_table("rigs")
