"""login_throttle: sign-in counters per (account, address) and per address

Replaces the lockout that counted failures per account and per address separately
(five wrong passwords locked an account for its owner everywhere; five from one
address, e.g. a clinic's TLS proxy, locked every account). One row per pair, updated
by a single atomic UPDATE before the password is checked (issue 14 item 1). The old
login_failures table is no longer written; it is left in place (empty once pruned).

Revision ID: 0008
Revises: 0007
Create Date: 2026-12-17 22:20:00
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0008"
down_revision: str | None = "0007"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "login_throttle",
        sa.Column("email", sa.String(length=254), nullable=False),
        sa.Column("address", sa.String(length=64), nullable=False),
        sa.Column("failures", sa.Integer(), nullable=False),
        sa.Column("first_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("last_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("blocked_until", sa.DateTime(timezone=True), nullable=True),
        sa.PrimaryKeyConstraint("email", "address", name=op.f("pk_login_throttle")),
    )


def downgrade() -> None:
    op.drop_table("login_throttle")
