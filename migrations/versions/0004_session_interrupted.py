"""sessions: 'interrupted' status, interrupted_at, status_reason

A session whose gateway stops heartbeating (killed, power cut) is marked
interrupted instead of staying 'running' for ever (issue 12 item 5).

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-17 18:15:00
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0004"
down_revision: str | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

_OLD = "status IN ('scheduled', 'running', 'paused', 'completed', 'aborted')"
_NEW = "status IN ('scheduled', 'running', 'paused', 'completed', 'aborted', 'interrupted')"


def upgrade() -> None:
    # Batch mode: SQLite can only change a CHECK constraint by rebuilding the table.
    with op.batch_alter_table("training_sessions", schema=None) as batch_op:
        batch_op.add_column(sa.Column("interrupted_at", sa.DateTime(timezone=True), nullable=True))
        batch_op.add_column(sa.Column("status_reason", sa.Text(), nullable=True))
        batch_op.drop_constraint(op.f("ck_training_sessions_status_known"), type_="check")
        batch_op.create_check_constraint("status_known", _NEW)


def downgrade() -> None:
    # An interrupted session did not finish: the old schema's nearest word is 'aborted'.
    op.execute("UPDATE training_sessions SET status = 'aborted' WHERE status = 'interrupted'")
    with op.batch_alter_table("training_sessions", schema=None) as batch_op:
        batch_op.drop_constraint(op.f("ck_training_sessions_status_known"), type_="check")
        batch_op.create_check_constraint("status_known", _OLD)
        batch_op.drop_column("status_reason")
        batch_op.drop_column("interrupted_at")
