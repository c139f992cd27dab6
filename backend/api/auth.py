from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, Request, Response, status
from fastapi.security import HTTPAuthorizationCredentials

from backend.api.deps import (
    SESSION_COOKIE,
    ClockDep,
    CurrentUser,
    SessionDep,
    SessionExpired,
    SessionIdle,
    SessionRevoked,
    SettingsDep,
    SubjectUser,
    bearer_scheme,
    get_current_user,
    request_token,
)
from backend.auth import throttle
from backend.auth.tokens import token_digest
from backend.errors import Unauthorized
from backend.schemas.common import ErrorBody
from backend.schemas.users import (
    AuthSession,
    LoginRequest,
    LoginResponse,
    Me,
    MeTraining,
    PasswordChange,
    SignOutResult,
)
from backend.services import users as user_service
from backend.settings import Settings

router = APIRouter(tags=["auth"])


def client_address(request: Request, settings: Settings) -> str:
    """The connecting peer, or the X-Forwarded-For client when the peer is a trusted
    proxy (DUET_TRUSTED_PROXIES; backend.auth.throttle.client_address)."""
    return throttle.client_address(
        request.client.host if request.client else None,
        request.headers.getlist("x-forwarded-for"),
        settings.trusted_proxy_networks,
    )


@router.post(
    "/auth/login",
    response_model=LoginResponse,
    responses={401: {"model": ErrorBody}, 429: {"model": ErrorBody}},
)
def login(
    body: LoginRequest,
    request: Request,
    response: Response,
    session: SessionDep,
    settings: SettingsDep,
    clock: ClockDep,
) -> LoginResponse:
    try:
        result = user_service.login(
            session,
            settings,
            email=body.email,
            password=body.password,
            address=client_address(request, settings),
            now=clock(),
        )
    except Unauthorized:
        # Keep the failure record although the request fails: it feeds the rate limit.
        session.commit()
        raise
    response.set_cookie(
        SESSION_COOKIE,
        result.token,
        max_age=result.expires_in_s,
        httponly=True,
        samesite="strict",
        # Forced on in production whatever DUET_COOKIE_SECURE says.
        secure=settings.session_cookie_secure,
        path="/",
    )
    return LoginResponse(
        access_token=result.token,
        expires_in_s=result.expires_in_s,
        user=Me.model_validate(result.user),
    )


#: OpenAPI: a credential is optional here (an empty requirement is "none"): signing out
#: or asking who is signed in without one is answered, not refused.
OPTIONAL_AUTH: dict[str, Any] = {"security": [{}]}


@router.post("/auth/logout", status_code=status.HTTP_204_NO_CONTENT, openapi_extra=OPTIONAL_AUTH)
def logout(
    request: Request,
    session: SessionDep,
    settings: SettingsDep,
    clock: ClockDep,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer_scheme)],
) -> Response:
    token = request_token(request, credentials)
    if token:
        user_service.logout(session, settings, token, clock())
    return _cookie_cleared(Response(status_code=status.HTTP_204_NO_CONTENT), settings)


def _cookie_cleared(response: Response, settings: Settings) -> Response:
    response.delete_cookie(
        SESSION_COOKIE,
        path="/",
        httponly=True,
        samesite="strict",
        secure=settings.session_cookie_secure,
    )
    return response


@router.post(
    "/auth/logout-all",
    response_model=SignOutResult,
    responses={401: {"model": ErrorBody}},
)
def logout_all(
    user: CurrentUser,
    response: Response,
    session: SessionDep,
    settings: SettingsDep,
    clock: ClockDep,
) -> SignOutResult:
    """Sign out everywhere: end every login of the caller, this one included (other
    browsers and devices, scripts' Bearer tokens). Websocket tickets of those logins
    can no longer be renewed."""
    ended = user_service.sign_out_everywhere(session, user, actor_id=user.id, now=clock())
    _cookie_cleared(response, settings)
    return SignOutResult(sessions_ended=ended)


@router.get("/me", response_model=Me, responses={401: {"model": ErrorBody}})
def me(user: CurrentUser) -> Me:
    return Me.model_validate(user)


@router.get(
    "/me/training",
    response_model=MeTraining,
    responses={401: {"model": ErrorBody}, 403: {"model": ErrorBody}},
)
def my_training(user: SubjectUser, session: SessionDep) -> MeTraining:
    """A subject-role user's own training context: the linked subject's code and its
    session now scheduled or in progress (None if none). The training view shows a
    live run only when the gateway's recorded session is this one. Other roles: 403."""
    context = user_service.training_context(session, user)
    return MeTraining(subject_code=context.subject_code, session_id=context.session_id)


@router.post(
    "/auth/change-password",
    status_code=status.HTTP_204_NO_CONTENT,
    responses={401: {"model": ErrorBody}, 422: {"model": ErrorBody}},
)
def change_password(
    body: PasswordChange,
    request: Request,
    user: CurrentUser,
    session: SessionDep,
    settings: SettingsDep,
    clock: ClockDep,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer_scheme)],
) -> Response:
    """Change your own password (the current one is required). Your other sessions end;
    the one making this request stays signed in. A wrong current password, or a new one
    too easy to guess, is a 422 naming the field."""
    token = request_token(request, credentials)
    user_service.change_own_password(
        session,
        user,
        current_password=body.current_password,
        new_password=body.new_password,
        keep_token_hash=token_digest(settings.secret_key, token) if token else None,
        now=clock(),
    )
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.get("/auth/session", response_model=AuthSession, openapi_extra=OPTIONAL_AUTH)
def auth_session(
    request: Request,
    session: SessionDep,
    settings: SettingsDep,
    clock: ClockDep,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer_scheme)],
) -> AuthSession:
    """Who is signed in, if anyone: the front end's probe on load.

    Unlike ``/me`` it answers 200 with ``user: null`` for an anonymous caller,
    because not being signed in is the expected state on the login page and
    browsers log every 4xx fetch as a console error. The check is ``/me``'s own.
    """
    try:
        user = get_current_user(request, session, settings, clock, credentials)
    except (SessionIdle, SessionExpired, SessionRevoked) as ended:
        return AuthSession(user=None, ended=ended.code, ended_message=ended.message)
    except Unauthorized:
        return AuthSession(user=None)
    return AuthSession(user=Me.model_validate(user))
