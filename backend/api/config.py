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
    return ClientConfig(version=__version__, environment=settings.env,
                        gateway_ws_url=settings.gateway_ws_url)
