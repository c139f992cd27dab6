"""User management: creation, first admin, login with rate limiting. Never commits."""

from __future__ import annotations

import logging
import secrets
from dataclasses import dataclass
from datetime import datetime, timedelta

from sqlalchemy.orm import Session

from backend.auth.passwords import DUMMY_HASH, hash_password, needs_rehash, verify_password
from backend.auth.tokens import new_token, token_digest
from backend.db.models import AuthSession, User
from backend.db.repositories.audit import record_audit
from backend.db.repositories.users import (
    AuthSessionRepository,
    LoginFailureRepository,
    UserRepository,
)
from backend.errors import Conflict, RateLimited, Unauthorized
from backend.settings import Settings

__all__ = ["LoginResult", "create_user", "ensure_admin", "login", "logout"]

log = logging.getLogger(__name__)


def create_user(
    session: Session,
    *,
    email: str,
    password: str,
    role: str,
    full_name: str | None = None,
    actor_id: int | None = None,
) -> User:
    users = UserRepository(session)
    if users.by_email(email) is not None:
        raise Conflict(
            f"A user with email {email} already exists", fields={"email": "already registered"}
        )
    user = users.add(
        User(
            email=email.lower(),
            full_name=full_name,
            role=role,
            password_hash=hash_password(password),
        )
    )
    record_audit(
        session,
        user_id=actor_id,
        action="user.create",
        entity="user",
        entity_id=user.id,
        detail={"role": role},
    )
    return user


def ensure_admin(session: Session, settings: Settings) -> str | None:
    """Create the first admin if none exists; return a generated password to show once."""
    users = UserRepository(session)
    if users.any_admin():
        return None
    email = settings.admin_email or "admin@duet.local"
    generated = None
    password = settings.admin_password
    if password is None:
        generated = password = secrets.token_urlsafe(12)
    existing = users.by_email(email)
    if existing is not None:
        existing.role = "admin"
        log.warning("promoted existing user %s to admin (no admin existed)", email)
        return None
    create_user(session, email=email, password=password, role="admin", full_name="Administrator")
    log.info("created the first admin account %s", email)
    return generated


@dataclass(frozen=True)
class LoginResult:
    token: str
    user: User
    expires_in_s: int


def login(
    session: Session, settings: Settings, *, email: str, password: str, address: str, now: datetime
) -> LoginResult:
    failures = LoginFailureRepository(session)
    window_start = now - timedelta(seconds=settings.login_window_s)
    by_email, by_address = failures.recent(email, address, window_start)
    if max(by_email, by_address) >= settings.login_max_failures:
        raise RateLimited(
            "Too many failed sign-in attempts; wait a minute and try again",
            headers={"Retry-After": str(settings.login_window_s)},
        )
    user = UserRepository(session).by_email(email)
    # Verify against a dummy hash for unknown accounts: same work, same answer.
    ok = verify_password(user.password_hash if user else DUMMY_HASH, password)
    if user is None or not ok or not user.is_active:
        failures.record(email, address, now)
        raise Unauthorized("Incorrect email or password")
    if needs_rehash(user.password_hash):
        user.password_hash = hash_password(password)
    failures.clear(email)
    failures.prune(window_start)
    token = new_token()
    AuthSessionRepository(session).add(
        AuthSession(
            user_id=user.id,
            token_hash=token_digest(settings.secret_key, token),
            created_at=now,
            expires_at=now + timedelta(seconds=settings.session_ttl_s),
        )
    )
    record_audit(session, user_id=user.id, action="auth.login", entity="user", entity_id=user.id)
    return LoginResult(token=token, user=user, expires_in_s=settings.session_ttl_s)


def logout(session: Session, settings: Settings, token: str, now: datetime) -> None:
    AuthSessionRepository(session).revoke(token_digest(settings.secret_key, token), now)
