"""Gateway configuration from ``DUET_*`` environment variables.

Same conventions as ``backend/settings.py`` (pydantic-settings, one prefix),
so one ``.env`` can configure both processes:

=============================  =====================================================
``DUET_ENV``                   development (default) | test | production
``DUET_BACKEND_URL``           e.g. http://127.0.0.1:8000; unset: uploads off
``DUET_RIG_TOKEN``             the rig's bearer token (``rig_…``); unset: uploads off
``DUET_GATEWAY_OUTBOX``        outbox directory (default ``var/outbox``)
``DUET_GATEWAY_REJECTED_MAX_COUNT``  uploads the backend refused, kept at most
                               (default 200; oldest deleted first, each logged)
``DUET_GATEWAY_REJECTED_MAX_BYTES``  and at most this many bytes (default 256 MiB)
``DUET_GATEWAY_ALLOWED_ORIGINS``  comma-separated browser origins for the websocket;
                               unset: derived from ``DUET_BACKEND_URL`` (see
                               :func:`default_allowed_origins`)
``DUET_GATEWAY_WS_PORT``       websocket port (default 8765; ``--ws-port`` wins)
``DUET_GATEWAY_WS_MAX_CONNECTIONS``  open websocket connections at most (default 64;
                               0: no limit); more are refused with HTTP 503
``DUET_GATEWAY_WS_MAX_PER_ADDRESS``  open connections per client address (default 8;
                               0: no limit); more get HTTP 429. Behind a proxy every
                               browser has the proxy's address: set it to the total
``DUET_GATEWAY_WS_MESSAGE_RATE``  valid messages per second per connection (default
                               100; 0: no limit); ``estop`` is never refused
``DUET_GATEWAY_WS_MESSAGE_BURST``  messages a connection may send at once (default 200)
``DUET_GATEWAY_WS_CONTROL_RATE``  set_mode, reset, start_protocol, pause, resume, stop,
                               set_driver per second per connection (default 2; 0: only
                               the message rate), bursts of ``…_CONTROL_BURST`` (10)
``DUET_TICKET_PUBLIC_KEY``     the backend's ticket public key (PEM or its one-line
                               base64 body), verifies websocket tickets outside
                               development; or ``DUET_TICKET_PUBLIC_KEY_FILE`` (PEM)
``DUET_GATEWAY_WS_URL``        where browsers reach this websocket (the backend reads
                               the same variable): the audience its tickets must name
                               (default ``ws://127.0.0.1:8765/ws``)
``DUET_RIG_POSITION_MIN_DEG``  the rig's hard lower position limit (default −30°)
``DUET_RIG_POSITION_MAX_DEG``  the rig's hard upper position limit (default 150°)
``DUET_LSL``                   on | off (default off): Lab Streaming Layer outlets, the
                               rig's state at 1 kHz and the protocol's events
                               (gateway/lsl.py; ``--lsl`` turns it on too)
``DUET_LSL_RIG_NAME``          the rig's name in the streams and their source_id
                               (default ``HOST:RIG``, e.g. ``lab1:sim``): keep it stable
``DUET_LSL_SUBJECT_CODE``      pseudonymous subject code for the stream description
``DUET_LSL_SESSION``           session label for the stream description
=============================  =====================================================
"""

from __future__ import annotations

import ipaddress
import urllib.parse
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, field_validator, model_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

from contracts.defaults import DEFAULT_BACKEND_ORIGIN, DEFAULT_GATEWAY_WS_URL, GATEWAY_WS_PORT
from gateway.stream.limits import StreamLimits
from training.envelope import DEFAULT_RIG_MAX_DEG, DEFAULT_RIG_MIN_DEG, Envelope

__all__ = ["VITE_DEV_PORT", "GatewaySettings", "default_allowed_origins"]

#: What an LSL rig name may hold (it becomes part of the streams' source_id).
_LABEL = r"^[A-Za-z0-9_.:/@-]+$"
#: A pseudonymous code or a session label: no spaces, no personal names' punctuation.
_CODE = r"^[A-Za-z0-9_-]*$"

#: The Vite dev server's port (``npm run dev``; frontend/vite.config.ts ``server.port``).
VITE_DEV_PORT = 5173


def _loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _origin(scheme: str, host: str, port: int | None) -> str:
    default_port = {"http": 80, "https": 443}.get(scheme)
    shown = f"[{host}]" if ":" in host else host
    # Browsers omit the scheme's default port from Origin.
    return f"{scheme}://{shown}" if port in (None, default_port) else f"{scheme}://{shown}:{port}"


def default_allowed_origins(backend_url: str | None) -> tuple[str, ...]:
    """The browser origins that may open the websocket when none are configured.

    The pages come from the backend, so its origin (from ``DUET_BACKEND_URL``)
    is the one browsers send; a loopback backend is reachable as both
    127.0.0.1 and localhost, which browsers treat as different origins, so
    both are allowed. The Vite dev server's loopback origins are added for
    ``npm run dev``. Pure; ``make run`` on ``DUET_PORT=9500`` gives
    ``http://127.0.0.1:9500`` and ``http://localhost:9500`` this way.
    """
    url = urllib.parse.urlsplit(backend_url or DEFAULT_BACKEND_ORIGIN)
    scheme = url.scheme.lower() or "http"
    host = (url.hostname or "127.0.0.1").lower()
    try:
        port = url.port
    except ValueError:  # not a port number: leave only what can be derived
        port = None
    hosts = ("127.0.0.1", "localhost") if _loopback(host) else (host,)
    found = [_origin(scheme, h, port) for h in hosts]
    found += [_origin("http", h, VITE_DEV_PORT) for h in ("127.0.0.1", "localhost")]
    return tuple(dict.fromkeys(found))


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
    gateway_rejected_max_count: int = Field(
        default=200,
        ge=1,
        description="Refused uploads kept in outbox/rejected; past it the oldest is deleted.",
    )
    gateway_rejected_max_bytes: int = Field(
        default=256 * 1024 * 1024,
        ge=1,
        description="Bytes kept in outbox/rejected; past it the oldest is deleted.",
    )
    gateway_allowed_origins: Annotated[tuple[str, ...] | None, NoDecode] = Field(
        default=None,
        description="Origins allowed to open the websocket (comma-separated in the env); "
        "unset: derived from backend_url (see allowed_origins).",
    )
    gateway_ws_port: int = Field(default=GATEWAY_WS_PORT, ge=0, le=65535)
    # Websocket limits (gateway/stream/limits.py; docs/websocket-protocol.md §4.9).
    gateway_ws_max_connections: int = Field(
        default=StreamLimits.max_connections,
        ge=0,
        le=100_000,
        description="Open websocket connections per gateway (0: no limit); more get 503.",
    )
    gateway_ws_max_per_address: int = Field(
        default=StreamLimits.max_connections_per_address,
        ge=0,
        le=100_000,
        description="Open websocket connections per client address (0: no limit); more get 429.",
    )
    gateway_ws_message_rate: float = Field(
        default=StreamLimits.message_rate_per_s,
        ge=0,
        le=100_000,
        allow_inf_nan=False,
        description="Valid messages per second per connection (0: no limit); estop is "
        "never refused.",
    )
    gateway_ws_message_burst: int = Field(
        default=StreamLimits.message_burst,
        ge=1,
        le=1_000_000,
        description="Messages a connection may send at once before the rate applies.",
    )
    ticket_public_key: str | None = Field(
        default=None,
        description="The backend's websocket-ticket public key (Ed25519; PEM or its one-line "
        "base64 body; several, comma-separated or PEM after PEM, while the key is rotated). "
        "Only verifies: it cannot make a ticket.",
    )
    ticket_public_key_file: Path | None = Field(
        default=None, description="A PEM file holding that key (instead of the variable)."
    )
    gateway_ws_url: str = Field(
        default=DEFAULT_GATEWAY_WS_URL,
        description="Where browsers reach this gateway's websocket; tickets must name it "
        "(claim aud). The backend reads the same variable to issue them.",
    )
    ticket_check_interval_s: float = Field(
        default=5.0,
        gt=0,
        description="How often the logins of open websockets are checked with the backend "
        "(a signed-out or deactivated user's socket closes within about this long).",
    )
    # The rig's hard position limits (both terminals). Everything else only
    # narrows them (training.envelope); the backend reads the same variables
    # to refuse ranges of motion the rig cannot do.
    rig_position_min_deg: float = Field(
        default=DEFAULT_RIG_MIN_DEG,
        ge=-180,
        le=180,
        allow_inf_nan=False,
        description="The rig's hard lower position limit, degrees (both terminals).",
    )
    rig_position_max_deg: float = Field(
        default=DEFAULT_RIG_MAX_DEG,
        ge=-180,
        le=180,
        allow_inf_nan=False,
        description="The rig's hard upper position limit, degrees (both terminals).",
    )

    # Lab Streaming Layer (gateway/lsl.py, docs/interoperability.md).
    lsl: bool = Field(
        default=False,
        description="Publish the rig's state and the protocol's events as LSL streams.",
    )
    lsl_rig_name: str | None = Field(
        default=None,
        min_length=1,
        max_length=100,
        pattern=_LABEL,
        description="The rig's name in the LSL streams and their source_id (default HOST:RIG).",
    )
    lsl_subject_code: str = Field(
        default="",
        max_length=64,
        pattern=_CODE,
        description="Pseudonymous subject code written into the LSL stream description "
        "(never a name: letters, digits, - and _).",
    )
    lsl_session: str = Field(
        default="",
        max_length=64,
        pattern=_CODE,
        description="Session label written into the LSL stream description.",
    )

    @model_validator(mode="after")
    def _rig_limits_ordered(self) -> GatewaySettings:
        if not self.rig_position_min_deg < self.rig_position_max_deg:
            raise ValueError(
                f"rig_position_min_deg ({self.rig_position_min_deg:g}°) must be below "
                f"rig_position_max_deg ({self.rig_position_max_deg:g}°)"
            )
        return self

    gateway_ws_control_rate: float = Field(
        default=StreamLimits.control_rate_per_s,
        ge=0,
        le=100_000,
        allow_inf_nan=False,
        description="Control commands (set_mode, reset, start_protocol, …) per second per "
        "connection (0: only the message rate).",
    )
    gateway_ws_control_burst: int = Field(
        default=StreamLimits.control_burst,
        ge=1,
        le=1_000_000,
        description="Control commands a connection may send at once.",
    )

    @property
    def stream_limits(self) -> StreamLimits:
        """The websocket limits these settings ask for."""
        return StreamLimits(
            max_connections=self.gateway_ws_max_connections,
            max_connections_per_address=self.gateway_ws_max_per_address,
            message_rate_per_s=self.gateway_ws_message_rate,
            message_burst=self.gateway_ws_message_burst,
            control_rate_per_s=self.gateway_ws_control_rate,
            control_burst=self.gateway_ws_control_burst,
        )

    @property
    def rig_envelope(self) -> Envelope:
        """The rig's hard limits from the settings (a serial rig's firmware may narrow them)."""
        return Envelope.symmetric_deg(self.rig_position_min_deg, self.rig_position_max_deg)

    @field_validator("gateway_allowed_origins", mode="before")
    @classmethod
    def _split_origins(cls, value: object) -> object:
        # "a, b" in the environment; a list/tuple when constructed in code.
        if isinstance(value, str):
            origins = tuple(o.strip().rstrip("/") for o in value.split(",") if o.strip())
            return origins or None  # empty: as if unset, not "refuse every browser"
        return value

    @field_validator(
        "backend_url",
        "rig_token",
        "ticket_public_key",
        "ticket_public_key_file",
        "lsl_rig_name",
        mode="before",
    )
    @classmethod
    def _empty_is_unset(cls, value: object) -> object:
        return None if isinstance(value, str) and not value.strip() else value

    @classmethod
    def standalone(cls, outbox: Path) -> GatewaySettings:
        """A development gateway with no backend and no rig token, ignoring .env and
        the environment's backend settings: what benchmarks and demos run against."""
        return cls(
            _env_file=None,
            env="development",
            backend_url=None,
            rig_token=None,
            gateway_outbox=outbox,
        )

    @property
    def development(self) -> bool:
        return self.env == "development"

    @property
    def allowed_origins(self) -> tuple[str, ...]:
        """The configured origins, else those derived from the backend's URL."""
        if self.gateway_allowed_origins is not None:
            return self.gateway_allowed_origins
        return default_allowed_origins(self.backend_url)

    @property
    def uploads_enabled(self) -> bool:
        return bool(self.backend_url and self.rig_token)

    def serve_problem(self) -> str | None:
        """Why the websocket gateway cannot start with these settings (None: it can).

        One place for the rule, so tests/backend/test_compose.py checks a deployment's
        environment against the same thing the gateway refuses at start-up.
        """
        if (
            not self.development
            and self.ticket_public_key is None
            and self.ticket_public_key_file is None
        ):
            return (
                f"DUET_ENV={self.env}: set DUET_TICKET_PUBLIC_KEY_FILE (or "
                "DUET_TICKET_PUBLIC_KEY) to the backend's websocket-ticket public key "
                "(`python -m backend keys ticket-keypair` makes the pair)"
            )
        try:
            self.ticket_key_pem()
        except (OSError, ValueError) as exc:
            return f"the websocket-ticket public key: {exc}"
        return None

    def ticket_key_pem(self) -> str | None:
        """The configured public key's text (validated as an Ed25519 public key), or None."""
        from gateway.stream.tickets import load_public_keys

        if self.ticket_public_key is not None:
            where, text = "DUET_TICKET_PUBLIC_KEY", self.ticket_public_key
        elif self.ticket_public_key_file is not None:
            where = f"DUET_TICKET_PUBLIC_KEY_FILE ({self.ticket_public_key_file})"
            try:
                text = self.ticket_public_key_file.read_text()
            except OSError as exc:
                raise ValueError(f"{where}: cannot read it ({exc.strerror})") from None
        else:
            return None
        try:
            load_public_keys(text)
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None
        return text
