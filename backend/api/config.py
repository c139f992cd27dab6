"""What the browser needs to know about this deployment, and its websocket tickets."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, Request
from fastapi.security import HTTPAuthorizationCredentials
from pydantic import BaseModel, Field

from backend import __version__
from backend.api.deps import (
    ClockDep,
    CurrentRig,
    CurrentUser,
    SessionDep,
    SettingsDep,
    bearer_scheme,
    request_token,
)
from backend.auth.tickets import issue_ticket
from backend.auth.tokens import token_digest
from backend.db.repositories.users import AuthSessionRepository
from backend.errors import Unauthorized
from backend.schemas.common import ErrorBody, StrictModel
from backend.services.users import training_context
from contracts.tickets import GrantClaims

router = APIRouter(tags=["config"])


class ClientConfig(BaseModel):
    version: str
    environment: str
    gateway_ws_url: str


@router.get("/config", response_model=ClientConfig)
def client_config(settings: SettingsDep, _user: CurrentUser) -> ClientConfig:
    return ClientConfig(
        version=__version__, environment=settings.env, gateway_ws_url=settings.gateway_ws_url
    )


class WebsocketTicket(BaseModel):
    ticket: str
    expires_in_s: int
    ws_url: str


TICKET_TTL_S = 60


@router.post(
    "/gateway/tickets",
    response_model=WebsocketTicket,
    tags=["gateway"],
    responses={401: {"model": ErrorBody}},
)
def websocket_ticket(
    request: Request,
    settings: SettingsDep,
    user: CurrentUser,
    session: SessionDep,
    clock: ClockDep,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer_scheme)],
) -> WebsocketTicket:
    """A short-lived ticket for the gateway websocket (`?ticket=`, and `renew` messages):
    an Ed25519-signed JWT naming this gateway (`aud`), the user, their role and this login
    (`sid`); a subject-role user's also names their subject and open session
    (docs/websocket-protocol.md §4.5). Browsers cannot put a Bearer header on a websocket."""
    token = request_token(request, credentials)
    sid = (
        AuthSessionRepository(session).live_id(token_digest(settings.secret_key, token), clock())
        if token
        else None
    )
    if sid is None:  # pragma: no cover - CurrentUser has just checked the same login
        raise Unauthorized("Session expired or invalid", headers={"WWW-Authenticate": "Bearer"})
    claims = GrantClaims(role=user.role, sid=str(sid))
    if user.role == "subject":
        context = training_context(session, user)
        claims = GrantClaims(
            role=user.role, sid=str(sid), subject=user.subject_id, session=context.session_id
        )
    ticket = issue_ticket(
        request.app.state.ticket_key,
        str(user.id),
        audience=settings.gateway_ws_url,
        ttl_s=TICKET_TTL_S,
        now=clock().timestamp(),
        **claims.model_dump(exclude_unset=True),
    )
    return WebsocketTicket(ticket=ticket, expires_in_s=TICKET_TTL_S, ws_url=settings.gateway_ws_url)


#: Logins one check may ask about (a gateway's open sockets; its connection cap is lower).
MAX_CHECKED_LOGINS = 1000


class LoginCheck(StrictModel):
    sids: list[Annotated[str, Field(max_length=20)]] = Field(
        max_length=MAX_CHECKED_LOGINS,
        description="The `sid` claims of the tickets of the gateway's open websockets.",
    )


class LoginCheckResult(BaseModel):
    ended: list[str] = Field(
        description="Those whose login has ended (signed out, expired, revoked, or the user "
        "deactivated): the gateway closes their sockets (close code 4410)."
    )


@router.post(
    "/rig/tickets/check",
    response_model=LoginCheckResult,
    tags=["gateway"],
    responses={401: {"model": ErrorBody}},
)
def check_ticket_logins(
    body: LoginCheck, _rig: CurrentRig, session: SessionDep, clock: ClockDep
) -> LoginCheckResult:
    """Which websocket tickets' logins have ended since they were issued. Gateways ask every
    few seconds for their open sockets, so signing out or deactivating a user closes their
    live view promptly, not a ticket lifetime later. Answers only ended/live, for any rig."""
    # Anything that is not a login id (never issued) has "ended" too.
    ids = {s: int(s) for s in body.sids if s.isascii() and s.isdigit() and int(s) < 2**63}
    live = AuthSessionRepository(session).live_ids(sorted(set(ids.values())), clock())
    return LoginCheckResult(ended=[s for s in body.sids if ids.get(s) not in live])
