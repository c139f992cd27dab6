"""users: subject_id (a subject-role login linked to its subject record)

A subject-role user trains one subject record and sees only it (issue 13 item 1).
Nullable, unique (one login per record), RESTRICT on delete (subject records are
archived, never deleted), and only a subject-role user may have one.

Revision ID: 0007
Revises: 0006
Create Date: 2026-12-17 20:50:00
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0007"
down_revision: str | None = "0006"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    # batch mode: SQLite cannot add constraints to an existing table, so Alembic
    # rebuilds it there; on PostgreSQL these are plain ALTER TABLE statements.
    with op.batch_alter_table("users", schema=None) as batch_op:
        batch_op.add_column(sa.Column("subject_id", sa.Integer(), nullable=True))
        batch_op.create_foreign_key(
            batch_op.f("fk_users_subject_id_subjects"),
            "subjects",
            ["subject_id"],
            ["id"],
            ondelete="RESTRICT",
        )
        batch_op.create_unique_constraint(batch_op.f("uq_users_subject_id"), ["subject_id"])
        batch_op.create_check_constraint(
            batch_op.f("ck_users_subject_link_role"), "role = 'subject' OR subject_id IS NULL"
        )


def downgrade() -> None:
    with op.batch_alter_table("users", schema=None) as batch_op:
        batch_op.drop_constraint(batch_op.f("ck_users_subject_link_role"), type_="check")
        batch_op.drop_constraint(batch_op.f("uq_users_subject_id"), type_="unique")
        batch_op.drop_constraint(batch_op.f("fk_users_subject_id_subjects"), type_="foreignkey")
        batch_op.drop_column("subject_id")
