"""audit trail: actor copies, client address, hash chain, append-only triggers

The audit table kept only a user id (set NULL when the user was deleted) and could be
edited (issue 14 item 4). Now each row also holds a copy of the actor's email and role
and the client address; ``user_id`` loses its foreign key (a row keeps who acted
whatever happens to the account); each row carries ``prev_hash`` and ``hash``, a
SHA-256 chain (backend.services.audit_chain); and triggers refuse UPDATE and DELETE
(and TRUNCATE on PostgreSQL).

Existing rows are kept: their actor copies are filled from the users table as it is
now, and they are chained in id order, before the triggers exist.

A later migration that rebuilds this table on SQLite (batch_alter_table copies it into
a new table) drops its triggers with the old table: it must create them again.

Revision ID: 0011
Revises: 0010
Create Date: 2026-12-18 00:00:00
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0011"
down_revision: str | None = "0010"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

# The SQL of backend.db.audit_guard as of this revision (a migration keeps its own copy).
_TRIGGERS = {
    "sqlite": [
        "CREATE TRIGGER audit_events_no_update BEFORE UPDATE ON audit_events "
        "BEGIN SELECT RAISE(ABORT, 'audit_events is append-only: UPDATE refused'); END",
        "CREATE TRIGGER audit_events_no_delete BEFORE DELETE ON audit_events "
        "BEGIN SELECT RAISE(ABORT, 'audit_events is append-only: DELETE refused'); END",
    ],
    "postgresql": [
        "CREATE OR REPLACE FUNCTION audit_events_refuse() RETURNS trigger LANGUAGE plpgsql "
        "AS $$ BEGIN RAISE EXCEPTION USING MESSAGE = 'audit_events is append-only: ' "
        "|| TG_OP || ' refused', ERRCODE = 'insufficient_privilege'; END $$",
        "CREATE TRIGGER audit_events_no_change BEFORE UPDATE OR DELETE ON audit_events "
        "FOR EACH ROW EXECUTE FUNCTION audit_events_refuse()",
        "CREATE TRIGGER audit_events_no_truncate BEFORE TRUNCATE ON audit_events "
        "FOR EACH STATEMENT EXECUTE FUNCTION audit_events_refuse()",
    ],
}
_DROP = {
    "sqlite": [
        "DROP TRIGGER IF EXISTS audit_events_no_update",
        "DROP TRIGGER IF EXISTS audit_events_no_delete",
    ],
    "postgresql": [
        "DROP TRIGGER IF EXISTS audit_events_no_change ON audit_events",
        "DROP TRIGGER IF EXISTS audit_events_no_truncate ON audit_events",
        "DROP FUNCTION IF EXISTS audit_events_refuse()",
    ],
}


def _chain_existing_rows() -> None:
    from backend.services.audit_chain import GENESIS, row_hash

    bind = op.get_bind()
    audit = sa.table(
        "audit_events",
        sa.column("id", sa.Integer),
        sa.column("at", sa.DateTime(timezone=True)),
        sa.column("user_id", sa.Integer),
        sa.column("actor_email", sa.String),
        sa.column("actor_role", sa.String),
        sa.column("address", sa.String),
        sa.column("action", sa.String),
        sa.column("entity", sa.String),
        sa.column("entity_id", sa.String),
        sa.column("detail", sa.JSON),
        sa.column("prev_hash", sa.String),
        sa.column("hash", sa.String),
    )
    users = sa.table("users", sa.column("id"), sa.column("email"), sa.column("role"))
    who = {r.id: (r.email, r.role) for r in bind.execute(sa.select(users))}
    rows = bind.execute(
        sa.select(
            audit.c.id,
            audit.c.at,
            audit.c.user_id,
            audit.c.action,
            audit.c.entity,
            audit.c.entity_id,
            audit.c.detail,
        ).order_by(audit.c.id)
    ).all()
    prev = GENESIS
    for r in rows:
        email, role = who.get(r.user_id, (None, None)) if r.user_id is not None else (None, None)
        at = r.at
        if isinstance(at, str):  # SQLite without the model's type: naive UTC text
            from datetime import datetime

            at = datetime.fromisoformat(at)
        row = {
            "id": r.id,
            "at": at,
            "user_id": r.user_id,
            "actor_email": email,
            "actor_role": role,
            "address": None,
            "action": r.action,
            "entity": r.entity,
            "entity_id": r.entity_id,
            "detail": r.detail,
            "prev_hash": prev,
        }
        digest = row_hash(row)
        bind.execute(
            audit.update()
            .where(audit.c.id == r.id)
            .values(actor_email=email, actor_role=role, prev_hash=prev, hash=digest)
        )
        prev = digest


def upgrade() -> None:
    with op.batch_alter_table("audit_events", schema=None) as batch_op:
        batch_op.drop_constraint("fk_audit_events_user_id_users", type_="foreignkey")
        batch_op.add_column(sa.Column("actor_email", sa.String(length=254), nullable=True))
        batch_op.add_column(sa.Column("actor_role", sa.String(length=16), nullable=True))
        batch_op.add_column(sa.Column("address", sa.String(length=64), nullable=True))
        batch_op.add_column(sa.Column("prev_hash", sa.String(length=64), nullable=True))
        batch_op.add_column(sa.Column("hash", sa.String(length=64), nullable=True))
        batch_op.create_index(batch_op.f("ix_audit_events_user_id"), ["user_id"], unique=False)
        batch_op.create_index(batch_op.f("ix_audit_events_action"), ["action"], unique=False)
        batch_op.create_index("ix_audit_events_entity", ["entity", "entity_id"], unique=False)
    _chain_existing_rows()
    with op.batch_alter_table("audit_events", schema=None) as batch_op:
        batch_op.alter_column("prev_hash", existing_type=sa.String(length=64), nullable=False)
        batch_op.alter_column("hash", existing_type=sa.String(length=64), nullable=False)
        batch_op.create_unique_constraint(batch_op.f("uq_audit_events_hash"), ["hash"])
    for statement in _TRIGGERS[op.get_bind().dialect.name]:
        op.execute(statement)


def downgrade() -> None:
    for statement in _DROP[op.get_bind().dialect.name]:
        op.execute(statement)
    with op.batch_alter_table("audit_events", schema=None) as batch_op:
        batch_op.drop_constraint(batch_op.f("uq_audit_events_hash"), type_="unique")
        batch_op.drop_index("ix_audit_events_entity")
        batch_op.drop_index(batch_op.f("ix_audit_events_action"))
        batch_op.drop_index(batch_op.f("ix_audit_events_user_id"))
        batch_op.drop_column("hash")
        batch_op.drop_column("prev_hash")
        batch_op.drop_column("address")
        batch_op.drop_column("actor_role")
        batch_op.drop_column("actor_email")
        batch_op.create_foreign_key(
            batch_op.f("fk_audit_events_user_id_users"),
            "users",
            ["user_id"],
            ["id"],
            ondelete="SET NULL",
        )
