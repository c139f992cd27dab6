"""The audit trail: the one place audit rows are written, searched, exported and verified.

Routers and services call :func:`record` and nothing else. Who (the user's id plus a
copy of their email and role), what (``action``), to which record (``entity`` and
``entity_id``), when (the app's clock), from where (the client address the request
context holds) and, for changes, the values before and after (in ``detail``).

Where a row is written:

* In a writing unit of work (POST, PATCH, …), the row belongs to that transaction:
  it is written when the transaction commits, and disappears with it when the change
  is rolled back. The chain head is read and the row chained at commit time, under a
  lock (PostgreSQL: a transaction-scoped advisory lock; SQLite: writers are serialized
  by BEGIN IMMEDIATE), so concurrent writers never fork the chain and the lock is held
  only while the transaction commits.
* In a read-only unit of work (GET: a subject viewed, an export), the row is written
  at once in its own short transaction, committed before the data is returned: no read
  of patient data is served whose audit row was not stored.

The database refuses UPDATE and DELETE on the table (``backend.db.audit_guard``);
:func:`verify_chain` walks the hash chain (``backend.services.audit_chain``).
"""

from __future__ import annotations

import contextvars
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from sqlalchemy import Select, event, func, insert, or_, select, text
from sqlalchemy.orm import Session, SessionTransaction, sessionmaker

from backend.db.base import utcnow
from backend.db.models import AuditEvent, User
from backend.db.session import READ_ONLY_FACTORY_INFO, is_read_only
from backend.services.audit_chain import (
    GENESIS,
    HASHED_FIELDS,
    Anchor,
    VerifyResult,
    jsonable,
    row_hash,
    verify,
)
from backend.services.csv_cells import csv_text

__all__ = [
    "CSV_COLUMNS",
    "AuditContext",
    "AuditFilters",
    "bind_context",
    "chain_head",
    "export_csv",
    "record",
    "reset_context",
    "search",
    "verify_chain",
]

#: PostgreSQL advisory lock key of the chain ("DUETAUDT"): one writer at a time appends.
CHAIN_LOCK_KEY = 0x4455455441554454
_PENDING = "duet_audit_pending"


@dataclass(frozen=True)
class AuditContext:
    """Where the current request comes from, and the app's clock (tests inject one)."""

    address: str | None
    clock: Callable[[], datetime] = utcnow


_CONTEXT: contextvars.ContextVar[AuditContext | None] = contextvars.ContextVar(
    "duet_audit_context", default=None
)


def bind_context(address: str | None, clock: Callable[[], datetime] = utcnow) -> Any:
    """Set the context for this request (middleware) or command (CLI); returns a token."""
    return _CONTEXT.set(AuditContext(address=address, clock=clock))


def reset_context(token: Any) -> None:
    _CONTEXT.reset(token)


def _context() -> AuditContext:
    return _CONTEXT.get() or AuditContext(address=None)


def record(
    session: Session,
    *,
    actor: User | int | None,
    action: str,
    entity: str,
    entity_id: str | int | None = None,
    detail: dict[str, Any] | None = None,
) -> None:
    """Record one audit event (see the module doc for when it is written).

    ``actor``: the user (or their id) acting; None for the system or an unknown caller
    (a failed login names the email tried in ``detail``). Never pass secrets in
    ``detail``: no passwords, no password hashes, no tokens."""
    context = _context()
    user = session.get(User, actor) if isinstance(actor, int) else actor
    entry = {
        "at": context.clock(),
        "user_id": user.id if user is not None else actor if isinstance(actor, int) else None,
        "actor_email": user.email if user is not None else None,
        "actor_role": user.role if user is not None else None,
        "address": None if context.address is None else context.address[:64],
        "action": action,
        "entity": entity,
        "entity_id": None if entity_id is None else str(entity_id)[:64],
        "detail": None if detail is None else jsonable(detail),
    }
    if is_read_only(session):
        factory: sessionmaker[Session] = session.info[READ_ONLY_FACTORY_INFO]
        with factory() as writer, writer.begin():
            writer.info[_PENDING] = [entry]
        return
    session.info.setdefault(_PENDING, []).append(entry)


@event.listens_for(Session, "before_commit")
def _append_pending(session: Session) -> None:
    entries = session.info.pop(_PENDING, None)
    if entries:
        _append(session, entries)


@event.listens_for(Session, "after_transaction_end")
def _forget_pending(session: Session, transaction: SessionTransaction) -> None:
    if transaction.parent is None:  # the outermost: rolled back (a commit took them already)
        session.info.pop(_PENDING, None)


def _append(session: Session, entries: Sequence[dict[str, Any]]) -> None:
    """Chain ``entries`` after the current head and insert them (under the chain lock)."""
    if session.get_bind().dialect.name == "postgresql":
        session.execute(text("SELECT pg_advisory_xact_lock(:key)"), {"key": CHAIN_LOCK_KEY})
    head = session.execute(
        select(AuditEvent.id, AuditEvent.hash).order_by(AuditEvent.id.desc()).limit(1)
    ).first()
    prev_id, prev_hash = (head.id, head.hash) if head is not None else (0, GENESIS)
    rows = []
    for entry in entries:
        row = {**entry, "id": prev_id + 1, "prev_hash": prev_hash}
        row["hash"] = row_hash(row)
        rows.append(row)
        prev_id, prev_hash = row["id"], row["hash"]
    session.execute(insert(AuditEvent), rows)


# --- reading ------------------------------------------------------------------------


@dataclass(frozen=True)
class AuditFilters:
    """Who, what, which record, when. ``action`` matches itself and its sub-actions
    (``export`` matches ``export.zip``); ``actor`` matches part of the email copied in."""

    user_id: int | None = None
    actor: str | None = None
    action: str | None = None
    entity: str | None = None
    entity_id: str | None = None
    since: datetime | None = None
    until: datetime | None = None

    def apply(self, query: Select[Any]) -> Select[Any]:
        if self.user_id is not None:
            query = query.where(AuditEvent.user_id == self.user_id)
        if self.actor:
            query = query.where(
                func.lower(AuditEvent.actor_email).contains(self.actor.lower(), autoescape=True)
            )
        if self.action:
            query = query.where(
                or_(
                    AuditEvent.action == self.action,
                    AuditEvent.action.startswith(self.action.rstrip(".") + ".", autoescape=True),
                )
            )
        if self.entity:
            query = query.where(AuditEvent.entity == self.entity)
        if self.entity_id:
            query = query.where(AuditEvent.entity_id == self.entity_id)
        if self.since is not None:
            query = query.where(AuditEvent.at >= self.since)
        if self.until is not None:
            query = query.where(AuditEvent.at < self.until)
        return query

    def as_detail(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items() if v is not None}


def search(
    session: Session, filters: AuditFilters, *, offset: int, limit: int
) -> tuple[list[AuditEvent], int]:
    """Matching rows, newest first, and how many match in all."""
    total = session.scalar(filters.apply(select(func.count()).select_from(AuditEvent))) or 0
    rows = session.scalars(
        filters.apply(select(AuditEvent)).order_by(AuditEvent.id.desc()).offset(offset).limit(limit)
    ).all()
    return list(rows), int(total)


#: The export: every hashed field, then the row's own hash (so a reader can re-check it).
CSV_COLUMNS = (*HASHED_FIELDS, "hash")


def export_csv(session: Session, filters: AuditFilters) -> str:
    """Matching rows oldest first as CSV (formula cells neutralised; ``detail`` as JSON)."""
    import json

    rows = session.scalars(filters.apply(select(AuditEvent)).order_by(AuditEvent.id)).all()

    def cells(row: AuditEvent) -> list[Any]:
        values = _as_dict(row)
        values["at"] = row.at.isoformat()
        values["detail"] = None if row.detail is None else json.dumps(row.detail, sort_keys=True)
        return [values[c] for c in CSV_COLUMNS]

    return csv_text(CSV_COLUMNS, (cells(r) for r in rows))


# --- verifying ------------------------------------------------------------------------


def _as_dict(row: AuditEvent) -> dict[str, Any]:
    return {c: getattr(row, c) for c in CSV_COLUMNS}


def _all_rows(session: Session) -> Iterator[dict[str, Any]]:
    result = session.execute(
        select(AuditEvent).order_by(AuditEvent.id).execution_options(yield_per=1000)
    )
    for row in result.scalars():
        yield _as_dict(row)
        session.expunge(row)


def verify_chain(session: Session, anchors: Sequence[Anchor] = ()) -> VerifyResult:
    """Walk every row in order; the result names the first broken row, if any."""
    return verify(_all_rows(session), anchors)


def chain_head(session: Session) -> Anchor | None:
    """The last row's id and hash: record it elsewhere to anchor the chain."""
    head = session.execute(
        select(AuditEvent.id, AuditEvent.hash).order_by(AuditEvent.id.desc()).limit(1)
    ).first()
    return None if head is None else Anchor(head.id, head.hash)
