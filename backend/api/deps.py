"""Request dependencies: database session, clock, current user, role checks."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from datetime import datetime, timedelta
from typing import Annotated

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy.orm import Session

from backend.auth.tokens import token_digest
from backend.db.models import AuthSession, Rig, User
from backend.db.repositories.users import AuthSessionRepository
from backend.db.session import session_scope
from backend.errors import Forbidden, Unauthorized
from backend.recordings.store import RecordingStore
from backend.settings import Settings
from contracts.tickets import Role

__all__ = [
    "READ_METHODS",
    "SESSION_COOKIE",
    "AdminUser",
    "ClockDep",
    "CurrentRig",
    "CurrentUser",
    "PasswordChangeRequired",
    "RecordingStoreDep",
    "SessionDep",
    "SessionExpired",
    "SessionIdle",
    "SessionRevoked",
    "SettingsDep",
    "StaffUser",
    "SubjectUser",
    "credential_is_live",
    "credential_refusal",
    "live_login",
    "require_roles",
]

SESSION_COOKIE = "duet_session"

bearer_scheme = HTTPBearer(auto_error=False, description="Token from POST /api/v1/auth/login")


def get_settings_dep(request: Request) -> Settings:
    settings: Settings = request.app.state.settings
    return settings


#: Requests that only read (RFC 9110 safe methods) get a read-only unit of work: on
#: SQLite no write lock, so an export or a dashboard never makes a write wait, and a
#: write attempted by one of them fails loudly. Authentication is part of that rule:
#: it reads, and the one write it needs on a read (a login's last use, at most once a
#: minute, ``touch_login``) is its own short write transaction.
READ_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})


def get_session(request: Request) -> Iterator[Session]:
    yield from session_scope(
        request.app.state.session_factory, read_only=request.method in READ_METHODS
    )


def get_clock(request: Request) -> Callable[[], datetime]:
    clock: Callable[[], datetime] = request.app.state.clock
    return clock


class PasswordChangeRequired(Forbidden):
    """403 for a user who must choose a new password first (after an admin reset)."""

    code = "password_change_required"


#: Routes a user who must change their password may still call (paths below /api/v1):
#: who am I, change it, sign out, the deployment's config.
PASSWORD_CHANGE_EXEMPT = frozenset(
    {
        "/me",
        "/auth/session",
        "/auth/change-password",
        "/auth/logout",
        "/auth/logout-all",
        "/config",
    }
)

SettingsDep = Annotated[Settings, Depends(get_settings_dep)]
# scope="function": commit before the response is sent, so a client acting on a 2xx
# always finds the write (the default "request" scope commits after sending).
SessionDep = Annotated[Session, Depends(get_session, scope="function")]
ClockDep = Annotated[Callable[[], datetime], Depends(get_clock)]


def request_token(request: Request, credentials: HTTPAuthorizationCredentials | None) -> str | None:
    if credentials is not None and credentials.scheme.lower() == "bearer":
        return credentials.credentials
    return request.cookies.get(SESSION_COOKIE)


_BEARER = {"WWW-Authenticate": "Bearer"}


class SessionIdle(Unauthorized):
    """401: the login was not used for DUET_SESSION_IDLE_S (the front end says so)."""

    code = "session_idle"


class SessionExpired(Unauthorized):
    """401: the login reached its lifetime, DUET_SESSION_TTL_S."""

    code = "session_expired"


class SessionRevoked(Unauthorized):
    """401: the login was ended: signed out (here or "everywhere"), password changed,
    or by an administrator."""

    code = "session_revoked"


#: A login's last use is written when at least this much time has passed since the
#: recorded one: one small write a minute per active login, not one per request.
TOUCH_EVERY_S = 60.0


def _duration(seconds: float) -> str:
    """A duration in words: "30 minutes", "12 hours"."""
    if seconds >= 3600 and seconds % 3600 == 0:
        value, unit = int(seconds // 3600), "hour"
    else:
        value, unit = max(1, round(seconds / 60)), "minute"
    return f"{value} {unit}{'' if value == 1 else 's'}"


def live_login(
    session: Session, settings: Settings, now: datetime, token: str
) -> tuple[AuthSession, User]:
    """The live login this token names and its user; otherwise 401 saying why.

    Ended logins say how they ended (idle, lifetime, signed out), in a sentence the
    front end shows on the login page; only the holder of the token ever sees it. An
    unknown token, or a deactivated user, is the plain "expired or invalid".
    """
    found = AuthSessionRepository(session).find(token_digest(settings.secret_key, token))
    if found is None or not found[1].is_active:
        raise Unauthorized("Session expired or invalid", headers=_BEARER)
    auth, user = found
    if auth.revoked_at is not None:
        raise SessionRevoked("You were signed out. Please sign in again.", headers=_BEARER)
    if auth.expires_at <= now:
        raise SessionExpired(
            f"Your sign-in ended after {_duration(settings.session_ttl_s)}. Please sign in again.",
            headers=_BEARER,
        )
    last_use = auth.last_seen_at or auth.created_at
    if now - last_use >= timedelta(seconds=settings.session_idle_s):
        raise SessionIdle(
            f"You were signed out after {_duration(settings.session_idle_s)} without "
            "activity. Please sign in again.",
            headers=_BEARER,
        )
    return auth, user


def touch_login(request: Request, session: Session, auth: AuthSession, now: datetime) -> None:
    """Record this use of the login (for the idle timeout), at most once a minute.

    A writing request writes in its own unit of work; a read-only one (GET) in a
    short transaction of its own, so reads stay read-only (see READ_METHODS).
    """
    if now - (auth.last_seen_at or auth.created_at) < timedelta(seconds=TOUCH_EVERY_S):
        return
    if request.method not in READ_METHODS:
        AuthSessionRepository(session).touch(auth.id, now, every_s=TOUCH_EVERY_S)
        return
    factory = request.app.state.session_factory
    with factory() as writer, writer.begin():
        AuthSessionRepository(writer).touch(auth.id, now, every_s=TOUCH_EVERY_S)


def get_current_user(
    request: Request,
    session: SessionDep,
    settings: SettingsDep,
    clock: ClockDep,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer_scheme)],
) -> User:
    token = request_token(request, credentials)
    if not token:
        raise Unauthorized("Not signed in", headers=_BEARER)
    now = clock()
    auth, user = live_login(session, settings, now, token)
    touch_login(request, session, auth, now)
    if user.must_change_password and _route_path(request) not in PASSWORD_CHANGE_EXEMPT:
        # Enforced here, not only in the front end: the generated password was seen by
        # the admin who reset it, so nothing else is served until it is replaced.
        raise PasswordChangeRequired(
            "Please choose a new password before continuing (POST /api/v1/auth/change-password)"
        )
    return user


def _route_path(request: Request) -> str:
    """The matched route's path template below the API prefix (e.g. ``/users/{user_id}``)."""
    route = request.scope.get("route")
    path = str(getattr(route, "path", request.url.path))
    return path.removeprefix("/api/v1")


CurrentUser = Annotated[User, Depends(get_current_user)]


def credential_is_live(
    session: Session, secret_key: str, now: datetime, token: str, *, idle_s: float | None = None
) -> bool:
    """Whether a bearer token or session cookie names a live login or rig (the yes/no
    form of :func:`credential_refusal`, for scripts such as the fuzz hooks; ``idle_s``
    adds the idle rule)."""
    from backend.db.repositories.sessions import RigRepository

    digest = token_digest(secret_key, token)
    if token.startswith("rig_"):
        return RigRepository(session).by_token_hash(digest) is not None
    return AuthSessionRepository(session).active_user(digest, now, idle_s=idle_s) is not None


def credential_refusal(
    session: Session, settings: Settings, now: datetime, token: str
) -> Unauthorized | None:
    """Why a bearer token or session cookie is not a live login or rig (None: it is).

    The request guard asks this before a protected route's body is read; the
    route's own dependency (get_current_user / get_current_rig) still decides who
    the caller is and what they may do. Only reads (the guard's unit of work is
    read-only): the login's last use is recorded by get_current_user.
    """
    from backend.db.repositories.sessions import RigRepository

    if token.startswith("rig_"):
        digest = token_digest(settings.secret_key, token)
        if RigRepository(session).by_token_hash(digest) is None:
            return Unauthorized("Session expired or invalid", headers=_BEARER)
        return None
    try:
        live_login(session, settings, now, token)
    except Unauthorized as refusal:
        return refusal
    return None


def require_roles(*roles: Role) -> Callable[[User], User]:
    def _check(user: CurrentUser) -> User:
        if user.role not in roles:
            raise Forbidden(f"This action needs the role {' or '.join(roles)}")
        return user

    return _check


AdminUser = Annotated[User, Depends(require_roles("admin"))]
#: Therapists and admins manage subject records; subjects do not.
StaffUser = Annotated[User, Depends(require_roles("admin", "therapist"))]
#: A subject-role login (the person training).
SubjectUser = Annotated[User, Depends(require_roles("subject"))]


def get_current_rig(
    session: SessionDep,
    settings: SettingsDep,
    clock: ClockDep,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer_scheme)],
) -> Rig:
    """Gateways authenticate with their rig token (``Authorization: Bearer rig_…``).

    Looked up on every request, so a rotated or revoked token fails at once. Its
    last use is recorded at most once a minute (rig endpoints are all writes, so
    this rides in the request's own unit of work)."""
    from backend.db.repositories.sessions import RigRepository
    from backend.services.rigs import touch_token

    if credentials is None or not credentials.credentials.startswith("rig_"):
        raise Unauthorized("A rig token is required", headers={"WWW-Authenticate": "Bearer"})
    rig = RigRepository(session).by_token_hash(
        token_digest(settings.secret_key, credentials.credentials)
    )
    if rig is None:
        raise Unauthorized(
            "Unknown, revoked or retired rig token", headers={"WWW-Authenticate": "Bearer"}
        )
    touch_token(rig, clock())
    return rig


CurrentRig = Annotated[Rig, Depends(get_current_rig)]


def get_recording_store(request: Request) -> RecordingStore:
    store: RecordingStore = request.app.state.recording_store
    return store


#: Where recording bytes live; the rows (``TaskRecordings``) say which bytes are whose.
RecordingStoreDep = Annotated[RecordingStore, Depends(get_recording_store)]
