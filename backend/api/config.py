"""What the browser needs to know about this deployment."""

from __future__ import annotations

from fastapi import APIRouter
from pydantic import BaseModel

from backend import __version__
from backend.api.deps import CurrentUser, SettingsDep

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


@router.post("/gateway/tickets", response_model=WebsocketTicket, tags=["gateway"])
def websocket_ticket(settings: SettingsDep, user: CurrentUser) -> WebsocketTicket:
    """A short-lived ticket for the gateway websocket (`?ticket=`), signed with the shared
    secret (gateway/stream/tickets.py); browsers cannot put a Bearer header on a websocket."""
    from gateway.stream.tickets import issue_ticket

    ticket = issue_ticket(settings.secret_key, str(user.id), ttl_s=TICKET_TTL_S, role=user.role)
    return WebsocketTicket(ticket=ticket, expires_in_s=TICKET_TTL_S, ws_url=settings.gateway_ws_url)
