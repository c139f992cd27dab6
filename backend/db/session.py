"""Engine and session factories, and the two kinds of unit of work: reading and writing.

SQLite gets proper transactional behaviour (BEGIN issued by SQLAlchemy, so
SAVEPOINTs work for test isolation) and enforced foreign keys.

Reads never block writes (DESIGN §1). On SQLite a writing unit of work starts
with BEGIN IMMEDIATE: it takes the write lock up front, so it waits its turn
instead of failing to upgrade a stale read snapshot. A *read-only* unit of work
starts with a plain (deferred) BEGIN: in WAL mode it reads a snapshot and takes
no lock that a writer or another reader waits on. Read-only sessions refuse to
write (``ReadOnlySessionError``), so a read that starts writing is a bug found
by the tests, not a "database is locked" found in production.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.engine import make_url
from sqlalchemy.orm import ORMExecuteState, Session, sessionmaker

__all__ = [
    "READ_ONLY_FACTORY_INFO",
    "ReadOnlySessionError",
    "create_db_engine",
    "is_read_only",
    "make_session_factory",
    "read_only_session",
    "session_scope",
]

#: Connection execution option: this unit of work only reads (deferred BEGIN on SQLite).
READ_ONLY_OPTION = "duet_read_only"
_READ_ONLY_INFO = "duet_read_only"
#: A read-only session's ``info`` holds its factory here: what must be written during a
#: read (an audit row) gets its own short write transaction from it.
READ_ONLY_FACTORY_INFO = "duet_factory"


class ReadOnlySessionError(RuntimeError):
    """A read-only unit of work tried to write (a programming error, never user input)."""


def create_db_engine(url: str, **kwargs: Any) -> Engine:
    parsed = make_url(url)
    if parsed.get_backend_name() == "sqlite":
        if parsed.database and parsed.database != ":memory:":
            Path(parsed.database).parent.mkdir(parents=True, exist_ok=True)
        engine = create_engine(
            url, connect_args={"check_same_thread": False, "timeout": 30}, **kwargs
        )
        _make_sqlite_transactional(engine)
        return engine
    return create_engine(url, pool_pre_ping=True, **kwargs)


def _make_sqlite_transactional(engine: Engine) -> None:
    # pysqlite's own implicit transaction handling breaks SAVEPOINT; the
    # SQLAlchemy-documented fix is to switch it off and emit BEGIN ourselves.
    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_connection: Any, _record: Any) -> None:
        dbapi_connection.isolation_level = None
        cursor = dbapi_connection.cursor()
        cursor.execute("PRAGMA foreign_keys=ON")
        cursor.execute("PRAGMA journal_mode=WAL")
        cursor.close()

    @event.listens_for(engine, "begin")
    def _on_begin(connection: Any) -> None:
        if connection.get_execution_options().get(READ_ONLY_OPTION):
            # Deferred: a WAL snapshot read holds no lock anyone else waits on.
            connection.exec_driver_sql("BEGIN")
        else:
            # IMMEDIATE: take the write lock up front. A deferred transaction that
            # read first cannot upgrade after another writer committed (SQLITE_BUSY
            # without waiting: "database is locked"); this one waits its turn instead.
            connection.exec_driver_sql("BEGIN IMMEDIATE")


def make_session_factory(engine: Engine) -> sessionmaker[Session]:
    return sessionmaker(bind=engine, expire_on_commit=False, autoflush=True)


def read_only_session(factory: sessionmaker[Session]) -> Session:
    """A session for a unit of work that only reads: no write lock, and writes refused."""
    session = factory(
        execution_options={READ_ONLY_OPTION: True},
        info={_READ_ONLY_INFO: True, READ_ONLY_FACTORY_INFO: factory},
    )
    event.listen(session, "before_flush", _refuse_flush)
    event.listen(session, "do_orm_execute", _refuse_dml)
    return session


def is_read_only(session: Session) -> bool:
    return bool(session.info.get(_READ_ONLY_INFO))


def _refuse_flush(session: Session, _context: Any, _instances: Any) -> None:
    # is_modified: an attribute set to its own value is not a write.
    if session.new or session.deleted or any(session.is_modified(o) for o in session.dirty):
        raise ReadOnlySessionError(
            "a read-only unit of work tried to write: use a writing session "
            "(a non-GET request) or a short separate write transaction"
        )


def _refuse_dml(state: ORMExecuteState) -> None:
    if state.is_insert or state.is_update or state.is_delete:
        raise ReadOnlySessionError("a read-only unit of work tried to execute a write statement")


def session_scope(factory: sessionmaker[Session], *, read_only: bool = False) -> Iterator[Session]:
    """One unit of work per request: commit on success, roll back on any error."""
    session = read_only_session(factory) if read_only else factory()
    try:
        yield session
        session.commit()
    except BaseException:
        session.rollback()
        raise
    finally:
        session.close()
