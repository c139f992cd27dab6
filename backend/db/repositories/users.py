"""Queries about users, logins and failed login attempts."""

from __future__ import annotations

from datetime import datetime, timedelta

from sqlalchemy import delete, func, select, update
from sqlalchemy.orm import Session

from backend.db.models import AuthSession, LoginFailure, TrainingSession, User

__all__ = ["AuthSessionRepository", "LoginFailureRepository", "UserRepository"]

#: A session the rig may be running now (or is about to): not yet ended.
_OPEN_SESSION_STATUSES = ("scheduled", "running", "paused")


class UserRepository:
    def __init__(self, session: Session) -> None:
        self.session = session

    def get(self, user_id: int) -> User | None:
        return self.session.get(User, user_id)

    def by_email(self, email: str) -> User | None:
        return self.session.scalar(select(User).where(func.lower(User.email) == email.lower()))

    def list(self) -> list[User]:
        return list(self.session.scalars(select(User).order_by(User.id)))

    def any_admin(self) -> bool:
        return self.session.scalar(select(User.id).where(User.role == "admin").limit(1)) is not None

    def count_active_admins(self) -> int:
        return int(
            self.session.scalar(
                select(func.count()).where(User.role == "admin", User.is_active.is_(True))
            )
            or 0
        )

    def by_subject(self, subject_id: int) -> User | None:
        """The login linked to a subject record (at most one: unique column)."""
        return self.session.scalar(select(User).where(User.subject_id == subject_id))

    def current_session_id(self, subject_id: int) -> str | None:
        """The subject's open session (running or paused first, else the newest
        scheduled), or None: what a subject-role user's training view may show."""
        return self.session.scalar(
            select(TrainingSession.id)
            .where(
                TrainingSession.subject_id == subject_id,
                TrainingSession.status.in_(_OPEN_SESSION_STATUSES),
            )
            .order_by(
                (TrainingSession.status == "scheduled").asc(),
                TrainingSession.created_at.desc(),
                TrainingSession.id,
            )
            .limit(1)
        )

    def add(self, user: User) -> User:
        self.session.add(user)
        self.session.flush()
        return user


class AuthSessionRepository:
    def __init__(self, session: Session) -> None:
        self.session = session

    def add(self, auth: AuthSession) -> AuthSession:
        self.session.add(auth)
        self.session.flush()
        return auth

    def active_user(
        self, token_hash: str, now: datetime, *, idle_s: float | None = None
    ) -> User | None:
        """The user of a live login: not signed out, not expired, user active, and
        (given ``idle_s``) used within the last ``idle_s`` seconds."""
        stmt = (
            select(User)
            .join(AuthSession, AuthSession.user_id == User.id)
            .where(
                AuthSession.token_hash == token_hash,
                AuthSession.revoked_at.is_(None),
                AuthSession.expires_at > now,
                User.is_active.is_(True),
            )
        )
        if idle_s is not None:
            stmt = stmt.where(
                func.coalesce(AuthSession.last_seen_at, AuthSession.created_at)
                > now - timedelta(seconds=idle_s)
            )
        return self.session.scalar(stmt)

    def find(self, token_hash: str) -> tuple[AuthSession, User] | None:
        """The login this token names and its user, live or not (the caller says why not)."""
        row = self.session.execute(
            select(AuthSession, User)
            .join(User, AuthSession.user_id == User.id)
            .where(AuthSession.token_hash == token_hash)
        ).first()
        return None if row is None else (row[0], row[1])

    def touch(self, auth_id: int, now: datetime, *, every_s: float) -> None:
        """Record a use of the login, unless one was recorded less than ``every_s`` ago
        (one guarded UPDATE: concurrent requests write it once)."""
        since = now - timedelta(seconds=every_s)
        self.session.execute(
            update(AuthSession)
            .where(
                AuthSession.id == auth_id,
                func.coalesce(AuthSession.last_seen_at, AuthSession.created_at) <= since,
            )
            .values(last_seen_at=now)
            .execution_options(synchronize_session=False)
        )

    def live_id(self, token_hash: str, now: datetime) -> int | None:
        """The id of the live login this token names (the ``sid`` of its websocket tickets)."""
        return self.session.scalar(
            select(AuthSession.id)
            .join(User, AuthSession.user_id == User.id)
            .where(
                AuthSession.token_hash == token_hash,
                AuthSession.revoked_at.is_(None),
                AuthSession.expires_at > now,
                User.is_active.is_(True),
            )
        )

    def live_ids(self, ids: list[int], now: datetime) -> set[int]:
        """Which of these logins are still live: not signed out, not expired, their user
        active (the same rule as :meth:`active_user`)."""
        if not ids:
            return set()
        return set(
            self.session.scalars(
                select(AuthSession.id)
                .join(User, AuthSession.user_id == User.id)
                .where(
                    AuthSession.id.in_(ids),
                    AuthSession.revoked_at.is_(None),
                    AuthSession.expires_at > now,
                    User.is_active.is_(True),
                )
            )
        )

    def last_logins(self) -> dict[int, datetime]:
        """Each user's latest login. Every login creates a session row, so the latest
        row's creation time is the last login; no separate column to keep in step."""
        rows = self.session.execute(
            select(AuthSession.user_id, func.max(AuthSession.created_at)).group_by(
                AuthSession.user_id
            )
        )
        return {user_id: at for user_id, at in rows if at is not None}

    def revoke_all(self, user_id: int, now: datetime, *, keep_token_hash: str | None = None) -> int:
        """Revoke every live session of a user (optionally sparing the caller's own)."""
        stmt = update(AuthSession).where(
            AuthSession.user_id == user_id, AuthSession.revoked_at.is_(None)
        )
        if keep_token_hash is not None:
            stmt = stmt.where(AuthSession.token_hash != keep_token_hash)
        result = self.session.execute(
            stmt.values(revoked_at=now).execution_options(synchronize_session="fetch")
        )
        return int(getattr(result, "rowcount", 0) or 0)

    def revoke(self, token_hash: str, now: datetime) -> None:
        auth = self.session.scalar(select(AuthSession).where(AuthSession.token_hash == token_hash))
        if auth is not None and auth.revoked_at is None:
            auth.revoked_at = now


class LoginFailureRepository:
    def __init__(self, session: Session) -> None:
        self.session = session

    def record(self, email: str, address: str, now: datetime) -> None:
        self.session.add(LoginFailure(email=email.lower(), address=address, at=now))
        self.session.flush()

    def recent(self, email: str, address: str, since: datetime) -> tuple[int, int]:
        """Failures since ``since`` for this account and for this address."""
        by_email = self.session.scalar(
            select(func.count()).where(LoginFailure.email == email.lower(), LoginFailure.at > since)
        )
        by_address = self.session.scalar(
            select(func.count()).where(LoginFailure.address == address, LoginFailure.at > since)
        )
        return int(by_email or 0), int(by_address or 0)

    def clear(self, email: str) -> None:
        self.session.execute(delete(LoginFailure).where(LoginFailure.email == email.lower()))

    def prune(self, before: datetime) -> None:
        self.session.execute(delete(LoginFailure).where(LoginFailure.at < before))
