"""rig token scope: token lifecycle columns on rigs, and subjects assigned to rigs

A rig token used to open sessions for any subject code (issue 14 item 2). Now a rig
opens sessions only for subjects assigned to it (rig_subjects, edited by staff) and
runs the sessions staff schedule for it. Its token can be rotated and revoked
(token_issued_at, token_revoked_at) and shows when it was last used
(token_last_used_at, written at most once a minute). Existing rigs get
token_issued_at = created_at.

Revision ID: 0009
Revises: 0008
Create Date: 2026-12-18 00:10:00
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0009"
down_revision: str | None = "0008"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("rigs", schema=None) as batch_op:
        batch_op.add_column(sa.Column("token_issued_at", sa.DateTime(timezone=True), nullable=True))
        batch_op.add_column(
            sa.Column("token_last_used_at", sa.DateTime(timezone=True), nullable=True)
        )
        batch_op.add_column(
            sa.Column("token_revoked_at", sa.DateTime(timezone=True), nullable=True)
        )
    op.execute("UPDATE rigs SET token_issued_at = created_at")
    op.create_table(
        "rig_subjects",
        sa.Column("rig_id", sa.Integer(), nullable=False),
        sa.Column("subject_id", sa.Integer(), nullable=False),
        sa.Column("assigned_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["rig_id"], ["rigs.id"], name=op.f("fk_rig_subjects_rig_id_rigs"), ondelete="CASCADE"
        ),
        sa.ForeignKeyConstraint(
            ["subject_id"],
            ["subjects.id"],
            name=op.f("fk_rig_subjects_subject_id_subjects"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("rig_id", "subject_id", name=op.f("pk_rig_subjects")),
    )
    op.create_index(
        op.f("ix_rig_subjects_subject_id"), "rig_subjects", ["subject_id"], unique=False
    )


def downgrade() -> None:
    op.drop_index(op.f("ix_rig_subjects_subject_id"), table_name="rig_subjects")
    op.drop_table("rig_subjects")
    with op.batch_alter_table("rigs", schema=None) as batch_op:
        batch_op.drop_column("token_revoked_at")
        batch_op.drop_column("token_last_used_at")
        batch_op.drop_column("token_issued_at")
