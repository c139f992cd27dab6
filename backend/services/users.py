"""User management: creation, first admin, login with rate limiting, role and activity
changes, password resets. Never commits. Every change an admin makes writes an audit row."""

from __future__ import annotations

import logging
import secrets
from dataclasses import dataclass
from datetime import datetime, timedelta

from sqlalchemy.orm import Session

from backend.auth import throttle
from backend.auth.passwords import (
    DUMMY_HASH,
    hash_password,
    needs_rehash,
    password_problem,
    verify_password,
)
from backend.auth.tokens import new_token, token_digest
from backend.db.models import AuthSession, Subject, User
from backend.db.repositories.audit import record_audit
from backend.db.repositories.subjects import SubjectRepository
from backend.db.repositories.users import (
    AuthSessionRepository,
    UserRepository,
)
from backend.errors import Conflict, FieldValidationError, NotFound, Unauthorized
from backend.schemas.users import MAX_PASSWORD_LENGTH, MIN_PASSWORD_LENGTH
from backend.settings import Settings

__all__ = [
    "UNCHANGED",
    "LoginResult",
    "TrainingContext",
    "UserRow",
    "change_own_password",
    "create_user",
    "ensure_admin",
    "get_user",
    "list_users",
    "login",
    "logout",
    "reset_password",
    "set_password",
    "set_subject",
    "sign_out_everywhere",
    "training_context",
    "update_user",
    "user_row",
]

log = logging.getLogger(__name__)


class _Unchanged:
    """Marks an optional argument that was not given (None means "unlink")."""

    def __repr__(self) -> str:
        return "UNCHANGED"


UNCHANGED = _Unchanged()


def create_user(
    session: Session,
    *,
    email: str,
    password: str,
    role: str,
    full_name: str | None = None,
    subject_code: str | None = None,
    actor_id: int | None = None,
) -> User:
    _check_password(password, "password", email=email, full_name=full_name)
    users = UserRepository(session)
    if users.by_email(email) is not None:
        raise Conflict(
            f"A user with email {email} already exists", fields={"email": "already registered"}
        )
    subject = None if subject_code is None else _linkable_subject(session, subject_code, role)
    user = users.add(
        User(
            email=email.lower(),
            full_name=full_name,
            role=role,
            password_hash=hash_password(password),
            subject=subject,
        )
    )
    detail: dict[str, object] = {"email": user.email, "role": role, "full_name": full_name}
    if subject is not None:
        detail["subject"] = subject.code
    record_audit(
        session,
        user_id=actor_id,
        action="user.create",
        entity="user",
        entity_id=user.id,
        detail=detail,
    )
    return user


def _linkable_subject(
    session: Session, code: str, role: str, *, for_user: User | None = None
) -> Subject:
    """The subject record with this code, if a ``role`` user may be linked to it."""
    if role != "subject":
        raise FieldValidationError(
            "Only a user with the subject role can be linked to a subject record",
            fields={"subject_code": "only for the subject role"},
        )
    subject = SubjectRepository(session).by_code(code)
    if subject is None:
        raise FieldValidationError(
            f"There is no subject record with the code {code}",
            fields={"subject_code": f"no subject record with the code {code}"},
        )
    holder = UserRepository(session).by_subject(subject.id)
    if holder is not None and holder is not for_user:
        raise Conflict(
            f"Subject {subject.code} is already linked to the login {holder.email}",
            fields={"subject_code": f"already linked to {holder.email}"},
        )
    return subject


def set_subject(
    session: Session, user: User, subject_code: str | None, *, actor_id: int | None
) -> User:
    """Link a subject-role user to the record with this code (None: unlink). Audited."""
    subject = (
        None
        if subject_code is None
        else _linkable_subject(session, subject_code, user.role, for_user=user)
    )
    _relink(session, user, subject, actor_id=actor_id)
    return user


def _relink(session: Session, user: User, subject: Subject | None, *, actor_id: int | None) -> None:
    before = user.subject
    if (before.id if before else None) == (subject.id if subject else None):
        return
    user.subject = subject
    session.flush()
    record_audit(
        session,
        user_id=actor_id,
        action="user.link_subject" if subject is not None else "user.unlink_subject",
        entity="user",
        entity_id=user.id,
        detail={
            "subject": {
                "from": before.code if before else None,
                "to": subject.code if subject else None,
            }
        },
    )


@dataclass(frozen=True)
class TrainingContext:
    """What a subject-role user's training view needs: whose run is theirs."""

    subject_code: str | None
    session_id: str | None


def training_context(session: Session, user: User) -> TrainingContext:
    subject = user.subject
    if subject is None:
        return TrainingContext(subject_code=None, session_id=None)
    return TrainingContext(
        subject_code=subject.code,
        session_id=UserRepository(session).current_session_id(subject.id),
    )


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
        existing.subject = None  # only a subject-role login is linked to a record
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
    # Counted before the check and committed, so concurrent attempts see it (429 if
    # this pair or address must wait; the password is then not checked).
    admission = throttle.admit(session, settings, email=email, address=address, now=now)
    session.commit()
    user = UserRepository(session).by_email(email)
    # Verify against a dummy hash for unknown accounts: same work, same answer.
    ok = verify_password(user.password_hash if user else DUMMY_HASH, password)
    if user is None or not ok or not user.is_active:
        # The email tried, never the password; which check failed is for the admin only.
        reason = "unknown_email" if user is None else "wrong_password" if not ok else "inactive"
        record_audit(
            session,
            user_id=None,
            action="auth.login_failed",
            entity="user",
            entity_id=user.id if user is not None else None,
            detail={"email": email, "reason": reason},
        )
        raise Unauthorized("Incorrect email or password")
    throttle.settle(session, admission, succeeded=True, now=now)
    if needs_rehash(user.password_hash):
        user.password_hash = hash_password(password)
    token = new_token()
    AuthSessionRepository(session).add(
        AuthSession(
            user_id=user.id,
            token_hash=token_digest(settings.secret_key, token),
            created_at=now,
            last_seen_at=now,
            expires_at=now + timedelta(seconds=settings.session_ttl_s),
        )
    )
    record_audit(session, user_id=user.id, action="auth.login", entity="user", entity_id=user.id)
    return LoginResult(token=token, user=user, expires_in_s=settings.session_ttl_s)


def logout(session: Session, settings: Settings, token: str, now: datetime) -> None:
    sessions = AuthSessionRepository(session)
    digest = token_digest(settings.secret_key, token)
    user = sessions.active_user(digest, now)
    sessions.revoke(digest, now)
    if user is not None:
        record_audit(
            session, user_id=user.id, action="auth.logout", entity="user", entity_id=user.id
        )


def sign_out_everywhere(
    session: Session, user: User, *, actor_id: int | None, now: datetime
) -> int:
    """End every login of ``user`` (this one included): "sign out everywhere", by the
    user or for them by an admin or the CLI. Returns how many ended; audited.

    The rows stay, marked revoked, so anything that checks a login later (a websocket
    ticket's renewal, the gateway's check of open sockets) finds it ended.
    """
    revoked = AuthSessionRepository(session).revoke_all(user.id, now)
    record_audit(
        session,
        user_id=actor_id,
        action="auth.logout_all" if actor_id == user.id else "user.sign_out",
        entity="user",
        entity_id=user.id,
        detail={"sessions_revoked": revoked},
    )
    return revoked


@dataclass(frozen=True)
class UserRow:
    """A user as the admin list shows it: the account plus its last login."""

    user: User
    last_login_at: datetime | None


def list_users(session: Session) -> list[UserRow]:
    last = AuthSessionRepository(session).last_logins()
    return [UserRow(u, last.get(u.id)) for u in UserRepository(session).list()]


def user_row(session: Session, user: User) -> UserRow:
    return UserRow(user, AuthSessionRepository(session).last_logins().get(user.id))


def get_user(session: Session, user_id: int) -> User:
    user = UserRepository(session).get(user_id)
    if user is None:
        raise NotFound(f"User {user_id} not found")
    return user


def update_user(
    session: Session,
    user: User,
    *,
    role: str | None = None,
    is_active: bool | None = None,
    subject_code: str | _Unchanged | None = UNCHANGED,
    actor_id: int | None,
    now: datetime,
) -> User:
    """Change a user's role, active flag and/or linked subject record.

    ``subject_code`` links a subject-role user to that record (None unlinks); a role
    changed away from subject unlinks as well. Each link change is its own audit row.

    Refuses (409) any change that would leave no active admin, whoever makes it:
    with none left, nobody could manage users from the interface again. Deactivating
    revokes every session of the user at once, so a token issued before stops working
    on its next request (the token check also requires an active user; this makes the
    revocation durable if the user is re-enabled later).
    """
    new_role = user.role if role is None else role
    new_active = user.is_active if is_active is None else is_active
    was_active_admin = user.role == "admin" and user.is_active
    stays_active_admin = new_role == "admin" and new_active
    if (
        was_active_admin
        and not stays_active_admin
        and UserRepository(session).count_active_admins() <= 1
    ):
        field = "is_active" if not new_active else "role"
        raise Conflict(
            f"{user.email} is the last active admin; make another user an admin first",
            fields={field: "would leave no active admin"},
        )
    # Resolve the link before changing anything: a bad code changes nothing.
    link: Subject | _Unchanged | None = UNCHANGED
    if not isinstance(subject_code, _Unchanged):
        link = (
            None
            if subject_code is None
            else _linkable_subject(session, subject_code, new_role, for_user=user)
        )
    elif new_role != "subject" and user.subject is not None:
        link = None
    if new_role != "subject" and link is None and user.subject is not None:
        # Unlink first: the role check constraint allows no link on another role.
        _relink(session, user, None, actor_id=actor_id)
    changes: dict[str, object] = {}
    if new_role != user.role:
        changes["role"] = {"from": user.role, "to": new_role}
        user.role = new_role
    if new_active != user.is_active:
        changes["is_active"] = {"from": user.is_active, "to": new_active}
        user.is_active = new_active
    if not isinstance(link, _Unchanged) and link is not None:
        _relink(session, user, link, actor_id=actor_id)
    elif link is None and user.subject is not None:
        _relink(session, user, None, actor_id=actor_id)
    if not changes:
        return user
    revoked = 0
    if not new_active:
        revoked = AuthSessionRepository(session).revoke_all(user.id, now)
        changes["sessions_revoked"] = revoked
    session.flush()
    action = (
        "user.deactivate"
        if "is_active" in changes and not new_active
        else "user.reactivate"
        if "is_active" in changes
        else "user.set_role"
    )
    record_audit(
        session, user_id=actor_id, action=action, entity="user", entity_id=user.id, detail=changes
    )
    return user


def set_password(
    session: Session, user: User, password: str, *, actor_id: int | None, now: datetime
) -> None:
    """An admin (or the CLI) sets a user's password; the user's sessions end."""
    _check_password(password, "password", email=user.email, full_name=user.full_name)
    _replace_password(
        session, user, password, action="user.set_password", actor_id=actor_id, now=now
    )


def reset_password(session: Session, user: User, *, actor_id: int | None, now: datetime) -> str:
    """Give the user a generated password, returned once and stored only as a hash."""
    password = secrets.token_urlsafe(12)  # 16 characters, ~96 bits
    # The admin has seen it: the user should replace it.
    _replace_password(
        session,
        user,
        password,
        action="user.reset_password",
        actor_id=actor_id,
        now=now,
        must_change=True,
    )
    return password


def change_own_password(
    session: Session,
    user: User,
    *,
    current_password: str,
    new_password: str,
    keep_token_hash: str | None,
    now: datetime,
) -> None:
    """The signed-in user changes their password; their other sessions end, this one stays."""
    if not verify_password(user.password_hash, current_password):
        # 422 naming the field, not 401: the caller is signed in, only this field is wrong.
        raise FieldValidationError(
            "The current password is not correct",
            fields={"current_password": "does not match"},
        )
    _check_password(new_password, "new_password", email=user.email, full_name=user.full_name)
    if verify_password(user.password_hash, new_password):
        raise FieldValidationError(
            "The new password must differ from the current one",
            fields={"new_password": "same as the current password"},
        )
    _replace_password(
        session,
        user,
        new_password,
        action="user.change_password",
        actor_id=user.id,
        now=now,
        must_change=False,
        keep_token_hash=keep_token_hash,
    )


def _replace_password(
    session: Session,
    user: User,
    password: str,
    *,
    action: str,
    actor_id: int | None,
    now: datetime,
    must_change: bool | None = None,
    keep_token_hash: str | None = None,
) -> None:
    """Store the new hash, end the user's sessions (but the one kept), audit how many."""
    user.password_hash = hash_password(password)
    if must_change is not None:
        user.must_change_password = must_change
    revoked = AuthSessionRepository(session).revoke_all(
        user.id, now, keep_token_hash=keep_token_hash
    )
    record_audit(
        session,
        user_id=actor_id,
        action=action,
        entity="user",
        entity_id=user.id,
        detail={"sessions_revoked": revoked},
    )


def _check_password(
    password: str, field: str, *, email: str | None = None, full_name: str | None = None
) -> None:
    # The length rule of the request schemas, for callers that bypass them (the CLI),
    # and the strength policy for everyone (backend.auth.passwords.password_problem).
    if not MIN_PASSWORD_LENGTH <= len(password) <= MAX_PASSWORD_LENGTH:
        raise FieldValidationError(
            f"Password must be {MIN_PASSWORD_LENGTH} to {MAX_PASSWORD_LENGTH} characters",
            fields={field: f"{MIN_PASSWORD_LENGTH} to {MAX_PASSWORD_LENGTH} characters"},
        )
    problem = password_problem(
        password, email=email, other_inputs=tuple(full_name.split()) if full_name else ()
    )
    if problem is not None:
        raise FieldValidationError(problem, fields={field: problem})
