"""Sign-in attempt counters (login_throttle), each step one atomic statement.

Every attempt is counted *before* its password is checked, by one conditional
UPDATE that both tests "not blocked" and increments: on PostgreSQL concurrent
UPDATEs of a row wait for each other and re-check the condition on the committed
row, and SQLite serialises writers (BEGIN IMMEDIATE), so N concurrent attempts can
never all read "below the limit". A success gives the place back afterwards.
"""

from __future__ import annotations

from collections.abc import Callable
from datetime import datetime

from sqlalchemy import Row, and_, case, delete, literal, or_, select, update
from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.orm import Session

from backend.db.base import UTCDateTime
from backend.db.models import LoginThrottle

__all__ = ["ADDRESS_ROW", "LoginAttemptRepository"]

#: The ``email`` of an address's own row: counts its failures on every account.
#: Never a real sign-in name (those contain "@").
ADDRESS_ROW = "*"

#: Given the new failure count and the row's first_at, when the next attempt may come
#: (None: not blocked).
BlockRule = Callable[[int, datetime], datetime | None]


class LoginAttemptRepository:
    def __init__(self, session: Session) -> None:
        self.session = session

    def admit(
        self,
        email: str,
        address: str,
        now: datetime,
        *,
        restart_before: datetime,
        restart_on: str,
        block: BlockRule,
    ) -> datetime | None:
        """Count one attempt for (email, address) unless it is blocked.

        Returns None when the attempt is let through (and counted), else the time the
        row is blocked until. The count restarts at 1 when the row's ``restart_on``
        column ("first_at": a fixed window; "last_at": idle time) is at or before
        ``restart_before``. Must run in the caller's write transaction; the row stays
        locked (PostgreSQL) until it commits.
        """
        row_key = and_(LoginThrottle.email == email, LoginThrottle.address == address)
        stamp = literal(now, UTCDateTime())
        restart = getattr(LoginThrottle, restart_on) <= restart_before
        counted: tuple[int, datetime] | None = self._row(
            self.session.execute(
                update(LoginThrottle)
                .where(
                    row_key,
                    or_(LoginThrottle.blocked_until.is_(None), LoginThrottle.blocked_until <= now),
                )
                .values(
                    failures=case((restart, 1), else_=LoginThrottle.failures + 1),
                    first_at=case((restart, stamp), else_=LoginThrottle.first_at),
                    last_at=stamp,
                    blocked_until=None,
                )
                .returning(LoginThrottle.failures, LoginThrottle.first_at)
                .execution_options(synchronize_session=False)
            ).first()
        )
        if counted is None and self._insert_first(email, address, now):
            counted = (1, now)
        if counted is None:
            # Blocked, or inserted by a concurrent attempt a moment ago: try once more.
            counted = self._row(
                self.session.execute(
                    update(LoginThrottle)
                    .where(
                        row_key,
                        or_(
                            LoginThrottle.blocked_until.is_(None),
                            LoginThrottle.blocked_until <= now,
                        ),
                    )
                    .values(failures=LoginThrottle.failures + 1, last_at=stamp, blocked_until=None)
                    .returning(LoginThrottle.failures, LoginThrottle.first_at)
                    .execution_options(synchronize_session=False)
                ).first()
            )
        if counted is None:
            until = self.session.scalar(select(LoginThrottle.blocked_until).where(row_key))
            return until or now
        failures, first_at = counted
        until = block(failures, first_at)
        if until is not None:
            self.session.execute(
                update(LoginThrottle)
                .where(row_key)
                .values(blocked_until=until)
                .execution_options(synchronize_session=False)
            )
        return None

    @staticmethod
    def _row(row: Row[int, datetime] | None) -> tuple[int, datetime] | None:
        return None if row is None else (int(row[0]), row[1])

    def _insert_first(self, email: str, address: str, now: datetime) -> bool:
        dialect = self.session.get_bind().dialect.name
        insert = postgresql.insert if dialect == "postgresql" else sqlite.insert
        result = self.session.execute(
            insert(LoginThrottle)
            .values(
                email=email,
                address=address,
                failures=1,
                first_at=now,
                last_at=now,
                blocked_until=None,
            )
            .on_conflict_do_nothing()
            .returning(LoginThrottle.failures)
        )
        # RETURNING, not rowcount: a skipped row returns nothing on both databases.
        return result.first() is not None

    def give_back(self, email: str, address: str) -> None:
        """An attempt that succeeded: it was counted as a failure up front."""
        self.session.execute(
            update(LoginThrottle)
            .where(LoginThrottle.email == email, LoginThrottle.address == address)
            .values(
                failures=case((LoginThrottle.failures > 0, LoginThrottle.failures - 1), else_=0),
                blocked_until=None,
            )
            .execution_options(synchronize_session=False)
        )

    def forget(self, email: str, address: str) -> None:
        self.session.execute(
            delete(LoginThrottle)
            .where(LoginThrottle.email == email, LoginThrottle.address == address)
            .execution_options(synchronize_session=False)
        )

    def prune(self, idle_before: datetime, now: datetime) -> None:
        """Drop rows with no attempt since ``idle_before`` and no block still running."""
        self.session.execute(
            delete(LoginThrottle)
            .where(
                LoginThrottle.last_at < idle_before,
                or_(
                    LoginThrottle.blocked_until.is_(None),
                    LoginThrottle.blocked_until <= now,
                ),
            )
            .execution_options(synchronize_session=False)
        )
