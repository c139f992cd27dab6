"""Configuration from DUET_* environment variables (and an optional .env file)."""

from __future__ import annotations

import ipaddress
from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import Field, SecretStr, ValidationInfo, field_validator, model_validator
from pydantic_core import PydanticCustomError
from pydantic_settings import BaseSettings, SettingsConfigDict

from backend.auth.passwords import password_problem
from backend.auth.secret_key import secret_key_problem
from contracts.defaults import (
    BACKEND_PORT,
    DEFAULT_BACKEND_ORIGIN,
    DEFAULT_GATEWAY_WS_URL,
    DEFAULT_SECRET_KEY,
)
from training.envelope import DEFAULT_RIG_MAX_DEG, DEFAULT_RIG_MIN_DEG, Envelope

IPNetwork = ipaddress.IPv4Network | ipaddress.IPv6Network

__all__ = ["DEFAULT_SECRET_KEY", "PROJECT_ROOT", "Settings", "get_settings"]

PROJECT_ROOT = Path(__file__).resolve().parent.parent
#: Only acceptable when DUET_ENV=development; production refuses to start with it.


class Settings(BaseSettings):
    model_config = SettingsConfigDict(
        env_prefix="DUET_", env_file=".env", extra="ignore", frozen=True
    )

    env: Literal["development", "test", "production"] = Field(
        default="development", description="Deployment environment."
    )
    database_url: str = Field(
        default=f"sqlite:///{PROJECT_ROOT / 'var' / 'duet.db'}",
        description="SQLAlchemy URL: sqlite:///path or postgresql+psycopg://user@host/db.",
    )
    recordings_dir: Path = Field(
        default=PROJECT_ROOT / "var" / "recordings",
        description="The file recording store: task recordings, content-addressed by SHA-256.",
    )
    recordings_backend: Literal["file"] = Field(
        default="file",
        description="Which recording store holds the bytes (an object store can be added here).",
    )
    secret_key: str = Field(default=DEFAULT_SECRET_KEY, min_length=16)
    ticket_private_key: SecretStr | None = Field(
        default=None,
        description="The Ed25519 key websocket tickets are signed with (PEM, or its base64 "
        "body on one line; `python -m backend keys ticket-keypair`). Gateways hold only the "
        "public half. Required in production (or ticket_private_key_file); development "
        "generates var/keys/ticket-private.pem.",
    )
    ticket_private_key_file: Path | None = Field(
        default=None, description="A PEM file holding that key (instead of the variable)."
    )
    host: str = "127.0.0.1"
    port: int = Field(default=BACKEND_PORT, ge=1, le=65535)
    admin_email: str | None = None
    admin_password: str | None = Field(
        default=None,
        description="The first admin's password: held to the password policy "
        "(backend.auth.passwords.password_problem); the backend refuses to start otherwise.",
    )
    session_ttl_s: int = Field(
        default=12 * 3600, ge=60, description="Login lifetime (absolute), seconds."
    )
    session_idle_s: int = Field(
        default=30 * 60,
        ge=60,
        description="A login unused for this long ends (idle timeout), besides its lifetime "
        "session_ttl_s. Any signed-in request counts as use (recorded at most once a minute).",
    )
    cookie_secure: bool = Field(
        default=False,
        description="Mark the session cookie Secure (set true behind HTTPS). Always on when "
        "DUET_ENV=production, whatever this says.",
    )
    login_max_failures: int = Field(
        default=5,
        ge=1,
        description="Wrong passwords for one account from one address before that pair must "
        "wait (the owner from another address is never held back by them).",
    )
    login_window_s: int = Field(
        default=60,
        ge=1,
        description="The first wait after login_max_failures, seconds; each further wrong "
        "password from that pair doubles it, up to login_max_delay_s.",
    )
    login_max_delay_s: int = Field(
        default=900, ge=1, description="The longest wait for one (account, address) pair."
    )
    login_address_max_failures: int = Field(
        default=100,
        ge=1,
        description="Wrong passwords from one address, on any accounts, within "
        "login_address_window_s before that address must wait for the window to pass.",
    )
    login_address_window_s: int = Field(default=600, ge=1)
    trusted_proxies: str = Field(
        default="",
        description="Comma-separated IPs/CIDRs of reverse proxies whose X-Forwarded-For is "
        "believed (the right-most address not in this list is the client). Empty: the "
        "header is ignored and the connecting address is the client.",
    )
    frontend_dist: Path = PROJECT_ROOT / "frontend" / "dist"
    gateway_ws_url: str = Field(
        default=DEFAULT_GATEWAY_WS_URL,
        description="Where browsers reach the rig's gateway websocket (make run starts one).",
    )
    allowed_origins: list[str] = Field(
        default_factory=lambda: [DEFAULT_BACKEND_ORIGIN, f"http://localhost:{BACKEND_PORT}"]
    )
    max_body_bytes: int = Field(
        default=1024 * 1024,
        ge=1024,
        description="Largest request body on JSON routes; bigger ones get 413 before they are "
        "read (the largest real one, a custom protocol, is a few kB).",
    )
    max_upload_bytes: int = Field(
        default=64 * 1024 * 1024,
        ge=1024,
        description="Largest task upload (POST /api/v1/rig/tasks, a Parquet recording; a 70 s "
        "task is about 6 MB).",
    )
    upload_clock_skew_s: float = Field(
        default=300.0,
        ge=0,
        description="How far a task's started_at may lie ahead of the backend's clock, or "
        "before its session was created, before the upload is refused (gateway clock skew).",
    )
    rig_heartbeat_timeout_s: float = Field(
        default=60.0,
        gt=0,
        description="A running session whose gateway has not sent a heartbeat for this long "
        "becomes 'interrupted' (gateways beat every 5 s).",
    )
    session_sweep_period_s: float = Field(
        default=10.0, gt=0, description="How often the backend looks for such sessions."
    )

    # The rig's hard position limits, degrees, both terminals: the same
    # variables and defaults as the gateway's (one .env configures both), so
    # the backend refuses a range of motion or session limits the rig cannot do.
    rig_position_min_deg: float = Field(
        default=DEFAULT_RIG_MIN_DEG,
        ge=-180,
        le=180,
        allow_inf_nan=False,
        description="The rig's hard lower position limit, degrees (DUET_RIG_POSITION_MIN_DEG).",
    )
    rig_position_max_deg: float = Field(
        default=DEFAULT_RIG_MAX_DEG,
        ge=-180,
        le=180,
        allow_inf_nan=False,
        description="The rig's hard upper position limit, degrees (DUET_RIG_POSITION_MAX_DEG).",
    )

    @property
    def rig_envelope(self) -> Envelope:
        """What the rig can do: subjects' ranges of motion and session limits must fit it."""
        return Envelope.symmetric_deg(self.rig_position_min_deg, self.rig_position_max_deg)

    @model_validator(mode="after")
    def _rig_limits_ordered(self) -> Settings:
        if not self.rig_position_min_deg < self.rig_position_max_deg:
            raise ValueError(
                f"rig_position_min_deg ({self.rig_position_min_deg:g}°) must be below "
                f"rig_position_max_deg ({self.rig_position_max_deg:g}°)"
            )
        return self

    @field_validator("admin_email", "admin_password", mode="before")
    @classmethod
    def _empty_is_unset(cls, value: object) -> object:
        # docker-compose passes ${DUET_ADMIN_PASSWORD:-} as "": that means "not set"
        # (generate one), not a too-short password that stops the backend.
        return None if isinstance(value, str) and not value.strip() else value

    @field_validator("admin_password", mode="after")
    @classmethod
    def _admin_password_policy(cls, value: str | None, info: ValidationInfo) -> str | None:
        if value is None:
            return None
        email = info.data.get("admin_email") or "admin@duet.local"
        problem = password_problem(value, email=email)
        if problem is not None:
            # PydanticCustomError: the message as written, without "Value error, ".
            raise PydanticCustomError("weak_password", problem)
        return value

    @field_validator("trusted_proxies")
    @classmethod
    def _proxies_parse(cls, value: str) -> str:
        for item in (part.strip() for part in value.split(",")):
            if item:
                try:
                    ipaddress.ip_network(item, strict=False)
                except ValueError:
                    raise ValueError(
                        f"DUET_TRUSTED_PROXIES: {item!r} is not an IP address or CIDR "
                        "network (e.g. 10.0.0.5 or 10.0.0.0/24)"
                    ) from None
        return value

    @property
    def trusted_proxy_networks(self) -> tuple[IPNetwork, ...]:
        return tuple(
            ipaddress.ip_network(item.strip(), strict=False)
            for item in self.trusted_proxies.split(",")
            if item.strip()
        )

    @field_validator("database_url")
    @classmethod
    def _known_driver(cls, value: str) -> str:
        if not value.startswith(("sqlite://", "postgresql+psycopg://", "postgresql://")):
            raise ValueError("must start with sqlite:// or postgresql+psycopg://")
        if value.startswith("postgresql://"):
            # psycopg 3 is the only PostgreSQL driver we ship.
            value = "postgresql+psycopg://" + value.removeprefix("postgresql://")
        return value

    @field_validator("ticket_private_key", "ticket_private_key_file", mode="before")
    @classmethod
    def _empty_key_is_unset(cls, value: object) -> object:
        return None if isinstance(value, str) and not value.strip() else value

    @property
    def session_cookie_secure(self) -> bool:
        """The session cookie's Secure flag: forced in production (served behind HTTPS)."""
        return self.cookie_secure or self.env == "production"

    @model_validator(mode="after")
    def _no_default_secret_outside_development(self) -> Settings:
        if self.env != "development" and self.secret_key == DEFAULT_SECRET_KEY:
            raise ValueError(
                f"DUET_SECRET_KEY must be set to a private random value when DUET_ENV={self.env}"
            )
        if self.env == "production":
            problem = secret_key_problem(self.secret_key)
            if problem is not None:
                raise PydanticCustomError("weak_secret_key", problem)
        return self

    @model_validator(mode="after")
    def _ticket_key_readable(self) -> Settings:
        from backend.auth.tickets import load_private_key
        from contracts.tickets import TicketKeyError

        if self.ticket_private_key is not None:
            where, read = "DUET_TICKET_PRIVATE_KEY", self.ticket_private_key.get_secret_value
        elif self.ticket_private_key_file is not None:
            path = self.ticket_private_key_file
            where = f"DUET_TICKET_PRIVATE_KEY_FILE ({path})"

            def read() -> str:
                try:
                    return path.read_text()
                except OSError as exc:
                    raise ValueError(f"{where}: cannot read it ({exc.strerror})") from None
        else:
            if self.env == "production":
                raise ValueError(
                    "DUET_ENV=production needs the websocket-ticket signing key: set "
                    "DUET_TICKET_PRIVATE_KEY_FILE (or DUET_TICKET_PRIVATE_KEY); "
                    "`python -m backend keys ticket-keypair --out DIR` makes a pair"
                )
            return self
        try:
            load_private_key(read())
        except TicketKeyError as exc:
            raise ValueError(f"{where}: {exc}") from None
        return self


@lru_cache
def get_settings() -> Settings:
    return Settings()
