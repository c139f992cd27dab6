"""auth_sessions.last_seen_at: a login's latest use, for the idle timeout

A login unused for DUET_SESSION_IDLE_S ends, besides its absolute lifetime
(issue 14 item 6). Written at most once a minute per login. Existing rows keep
NULL, which counts as their creation time.

Revision ID: 0010
Revises: 0009
Create Date: 2026-12-18 00:10:00
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0010"
down_revision: str | None = "0009"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("auth_sessions") as batch:
        batch.add_column(sa.Column("last_seen_at", sa.DateTime(timezone=True), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("auth_sessions") as batch:
        batch.drop_column("last_seen_at")
