"""Gateway configuration from ``DUET_*`` environment variables.

Same conventions as ``backend/settings.py`` (pydantic-settings, one prefix),
so one ``.env`` can configure both processes:

=============================  =====================================================
``DUET_ENV``                   development (default) | test | production
``DUET_BACKEND_URL``           e.g. http://127.0.0.1:8000; unset: uploads off
``DUET_RIG_TOKEN``             the rig's bearer token (``rig_…``); unset: uploads off
``DUET_GATEWAY_OUTBOX``        outbox directory (default ``var/outbox``)
``DUET_GATEWAY_ALLOWED_ORIGINS``  comma-separated browser origins for the websocket
``DUET_GATEWAY_WS_PORT``       websocket port (default 8765; ``--ws-port`` wins)
``DUET_SECRET_KEY``            verifies websocket tickets outside development
=============================  =====================================================
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

__all__ = ["DEFAULT_ALLOWED_ORIGINS", "GatewaySettings"]

#: The backend's own pages and the Vite dev server (``npm run dev``).
DEFAULT_ALLOWED_ORIGINS: tuple[str, ...] = (
    "http://127.0.0.1:8000",
    "http://localhost:8000",
    "http://127.0.0.1:5173",
    "http://localhost:5173",
)
#: Must match ``backend.settings.DEFAULT_SECRET_KEY`` (not imported: the
#: gateway does not depend on the backend package).
_DEFAULT_SECRET_KEY = "duet-development-secret-change-me"


class GatewaySettings(BaseSettings):
    """Validated gateway settings; construct with keywords in tests."""

    model_config = SettingsConfigDict(
        env_prefix="DUET_", env_file=".env", extra="ignore", frozen=True
    )

    env: Literal["development", "test", "production"] = Field(
        default="development",
        description="development: loopback only, websocket clients need no ticket.",
    )
    backend_url: str | None = Field(default=None, description="Backend base URL.")
    rig_token: str | None = Field(default=None, description="Bearer token of this rig.")
    gateway_outbox: Path = Field(default=Path("var/outbox"), description="Outbox directory.")
    gateway_allowed_origins: Annotated[tuple[str, ...], NoDecode] = Field(
        default=DEFAULT_ALLOWED_ORIGINS,
        description="Origins allowed to open the websocket (comma-separated in the env).",
    )
    gateway_ws_port: int = Field(default=8765, ge=0, le=65535)
    secret_key: str = Field(default=_DEFAULT_SECRET_KEY, min_length=16)

    @field_validator("gateway_allowed_origins", mode="before")
    @classmethod
    def _split_origins(cls, value: object) -> object:
        # "a, b" in the environment; a list/tuple when constructed in code.
        if isinstance(value, str):
            return tuple(o.strip().rstrip("/") for o in value.split(",") if o.strip())
        return value

    @field_validator("backend_url", "rig_token", mode="before")
    @classmethod
    def _empty_is_unset(cls, value: object) -> object:
        return None if isinstance(value, str) and not value.strip() else value

    @property
    def development(self) -> bool:
        return self.env == "development"

    @property
    def uploads_enabled(self) -> bool:
        return bool(self.backend_url and self.rig_token)

    @property
    def ticket_secret(self) -> str | None:
        """The secret tickets are verified with; None when only the default exists.

        Outside development the default secret is refused (as the backend
        does): anyone reading the source could forge tickets with it.
        """
        if self.secret_key == _DEFAULT_SECRET_KEY and not self.development:
            return None
        return self.secret_key
