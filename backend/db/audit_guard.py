"""The database refuses to change or remove audit rows: triggers on ``audit_events``.

SQLite: BEFORE UPDATE and BEFORE DELETE triggers that RAISE(ABORT). PostgreSQL: a
row trigger BEFORE UPDATE OR DELETE and a statement trigger BEFORE TRUNCATE (which
fires no row trigger), both raising. Inserts are the only write left.

Migration 0011 creates the same triggers (migrations keep their own copy of the SQL:
a migration must not change when this module does). :func:`install` attaches them to
the table's ``after_create`` so a schema built with ``metadata.create_all`` (benchmarks,
scratch databases) is guarded too.

Limits: whoever can run DDL on the database (its owner, a superuser) can drop or
disable the triggers; the hash chain (``backend.services.audit_chain``) is what shows
an edit made that way.
"""

from __future__ import annotations

from typing import Any

from sqlalchemy import Table, event

__all__ = ["APPEND_ONLY_MESSAGE", "drop_statements", "install", "trigger_statements"]

APPEND_ONLY_MESSAGE = "audit_events is append-only"

_SQLITE = [
    "CREATE TRIGGER audit_events_no_update BEFORE UPDATE ON audit_events "
    f"BEGIN SELECT RAISE(ABORT, '{APPEND_ONLY_MESSAGE}: UPDATE refused'); END",
    "CREATE TRIGGER audit_events_no_delete BEFORE DELETE ON audit_events "
    f"BEGIN SELECT RAISE(ABORT, '{APPEND_ONLY_MESSAGE}: DELETE refused'); END",
]
_POSTGRES = [
    "CREATE OR REPLACE FUNCTION audit_events_refuse() RETURNS trigger LANGUAGE plpgsql AS $$ "
    # No percent sign (a RAISE format): drivers with the pyformat style would read it.
    f"BEGIN RAISE EXCEPTION USING MESSAGE = '{APPEND_ONLY_MESSAGE}: ' || TG_OP || ' refused', "
    "ERRCODE = 'insufficient_privilege'; END $$",
    "CREATE TRIGGER audit_events_no_change BEFORE UPDATE OR DELETE ON audit_events "
    "FOR EACH ROW EXECUTE FUNCTION audit_events_refuse()",
    "CREATE TRIGGER audit_events_no_truncate BEFORE TRUNCATE ON audit_events "
    "FOR EACH STATEMENT EXECUTE FUNCTION audit_events_refuse()",
]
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


def trigger_statements(dialect: str) -> list[str]:
    """The SQL that makes ``audit_events`` append-only on this dialect."""
    if dialect == "sqlite":
        return list(_SQLITE)
    if dialect == "postgresql":
        return list(_POSTGRES)
    raise ValueError(f"no append-only triggers for the {dialect} dialect")


def drop_statements(dialect: str) -> list[str]:
    """The SQL that removes them (downgrades, and tests that tamper on purpose)."""
    return list(_DROP[dialect])


def install(table: Table) -> None:
    """Create the triggers whenever ``metadata.create_all`` creates ``table``."""

    @event.listens_for(table, "after_create")
    def _guard(target: Table, connection: Any, **_kw: Any) -> None:
        for statement in trigger_statements(connection.dialect.name):
            connection.exec_driver_sql(statement)
