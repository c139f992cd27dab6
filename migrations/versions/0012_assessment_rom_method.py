"""assessments.rom_method: how a range of motion was measured

A range of motion can now be measured on the rig (issue 16 item 1): ``passive``
(the therapist moves the handle to each end) or ``active`` (the subject does), or
entered from a ``goniometer`` reading. Existing rows keep NULL (not recorded).

Revision ID: 0012
Revises: 0011
Create Date: 2026-12-18 07:40:00
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0012"
down_revision: str | None = "0011"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    # A plain ADD COLUMN (no batch rebuild on SQLite): nullable, no default.
    op.add_column("assessments", sa.Column("rom_method", sa.String(16), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("assessments") as batch:
        batch.drop_column("rom_method")
