"""Websocket messages, gateway ↔ browser (docs/websocket-protocol.md).

The one definition of what crosses the websocket: the gateway validates with
these models, and the front end's TypeScript types are generated from
:func:`json_schemas` (``make openapi``), so neither side keeps a copy.

Pure and sans-I/O: text in, validated message out, and text out for what the
server sends. The websocket server is a thin shell that calls
:func:`parse_client_message` on each frame received and :func:`encode_message`
for what it sends (``samples`` batches, the hot path, are written by
``gateway.stream.messages.encode_samples`` without a model per batch).

- Every message is one JSON object with a ``"type"`` discriminator.
- Client → server messages are validated strictly (``extra="forbid"``, no
  type coercion, finite numbers, bounded strings, at most
  :data:`MAX_CLIENT_MESSAGE_BYTES`): anything else raises
  :class:`ProtocolError` naming the offending field, which the server turns
  into an ``error`` message with :meth:`ProtocolError.to_message`.
- JSON carries degrees and seconds (units at the edge, DESIGN.md); it never
  carries NaN or Infinity: a value that is not available is ``null``.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal, TypeAlias

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    JsonValue,
    TypeAdapter,
    ValidationError,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from contracts.defaults import ROM_CHECK_MIN_SPAN_DEG, SAMPLE_RATE_HZ
from contracts.protocols import TEMPLATE_NAMES
from training.difficulty import Difficulty, DifficultyDirection

__all__ = [
    "LIMB_POSITION_MAX_DEG",
    "LIMB_VELOCITY_MAX_DPS",
    "MAX_CLIENT_MESSAGE_BYTES",
    "NULLABLE_CHANNELS",
    "SAMPLE_CHANNELS",
    "SCHEMA_VERSION",
    "AuthMode",
    "ClientMessage",
    "CommsCounters",
    "DifficultyMessage",
    "Direction",
    "ErrorMessage",
    "EstopCommand",
    "EventKind",
    "EventMessage",
    "FaultInfo",
    "FaultMessage",
    "HelloMessage",
    "LimbInputCommand",
    "LoopHealth",
    "Mode",
    "OutboxStatus",
    "Pattern",
    "PauseCommand",
    "PingCommand",
    "PongMessage",
    "ProtocolError",
    "ProtocolStatus",
    "ReferenceMessage",
    "RenewCommand",
    "ResetCommand",
    "ResumeCommand",
    "RigKind",
    "RigLifecycle",
    "RomCheckCancelCommand",
    "RomCheckCaptureCommand",
    "RomCheckMessage",
    "RomCheckStartCommand",
    "RomMethod",
    "RomSide",
    "RomStatus",
    "RunnerStatus",
    "SamplesMessage",
    "ServerMessage",
    "SetDriverCommand",
    "SetModeCommand",
    "StartProtocolCommand",
    "StateMessage",
    "StepKind",
    "StopCommand",
    "encode_message",
    "json_schemas",
    "parse_client_message",
    "parse_server_message",
]

#: Bumped on any incompatible change; sent in ``hello``. Clients refuse a
#: schema_version they do not know.
SCHEMA_VERSION = 1
#: Longest client message accepted (UTF-8 bytes). Inline protocol specs are
#: the only large messages, and a few KiB is plenty for them.
MAX_CLIENT_MESSAGE_BYTES = 64 * 1024

#: Channels of a ``samples`` batch, in wire order (after "type" and "seq").
SAMPLE_CHANNELS: tuple[str, ...] = (
    "t",
    "theta_1",
    "theta_2",
    "theta_ref",
    "theta_upper",
    "theta_lower",
    "omega_1",
    "omega_2",
    "duty",
)
#: Channels that are null where no reference is loaded (between tasks).
NULLABLE_CHANNELS: tuple[str, ...] = ("theta_ref", "theta_upper", "theta_lower")

Mode: TypeAlias = Literal["passive-driven", "active-assisted", "active-resisted"]
Direction: TypeAlias = Literal["left-to-right", "right-to-left"]
Pattern: TypeAlias = Literal["bimanual", "unilateral"]
RigKind: TypeAlias = Literal["sim", "serial"]
AuthMode: TypeAlias = Literal["none", "token", "cookie"]
#: The rig's lifecycle state, or "disconnected" when it is configured but its
#: link is down (serial port gone; the driver reconnects in the background).
RigLifecycle: TypeAlias = Literal["unconfigured", "inactive", "active", "disconnected", "finalized"]
#: Range-of-motion check (issue 16): which handle, who moves it, where the check is.
RomSide: TypeAlias = Literal["left", "right"]
RomMethod: TypeAlias = Literal["passive", "active"]
RomStatus: TypeAlias = Literal["running", "captured", "cancelled", "faulted"]
StepKind: TypeAlias = Literal["idle", "countdown", "practice", "task", "rest", "phase_rest", "done"]
RunnerStatus: TypeAlias = Literal["idle", "running", "paused", "stopped", "finished", "faulted"]
EventKind: TypeAlias = Literal[
    "beep",
    "protocol_start",
    "protocol_end",
    "phase_start",
    "phase_end",
    "task_start",
    "task_end",
    "rest_start",
    "rest_end",
    "score",
    "retry",
    "paused",
    "resumed",
    "stopped",
    "estop",
    "reset",
    "mode_changed",
    "align",
]

_Id = Annotated[str, Field(min_length=1, max_length=64)]
_Count = Annotated[int, Field(ge=0)]
_Side = Annotated[int, Field(ge=1, le=2)]  # handle 1 or 2 (strict: true is not 1)


class _Message(BaseModel):
    # The serialisation schema lists every field as required: the gateway always sends them.
    model_config = ConfigDict(
        extra="forbid",
        frozen=True,
        strict=True,
        allow_inf_nan=False,
        json_schema_serialization_defaults_required=True,
    )


# =========================================================================
# client → server
# =========================================================================


class EstopCommand(_Message):
    """Stop now: the supervisor latches an e-stop fault (both handles free)."""

    type: Literal["estop"]
    source: Literal["button", "keyboard", "gamepad"] = "button"


class ResetCommand(_Message):
    """Clear a latched fault. Needs ``confirm: true``; the supervisor still
    refuses unless both handles are at rest inside their limits."""

    type: Literal["reset"]
    # bool + validator rather than Literal[True], which would also accept 1.
    confirm: bool

    @field_validator("confirm")
    @classmethod
    def _must_confirm(cls, v: bool) -> bool:
        if v is not True:
            raise ValueError("confirm must be true")
        return v


class StartProtocolCommand(_Message):
    """Start a session: a named protocol template, or an inline spec (validated
    by the protocol runner against training's protocol schema)."""

    type: Literal["start_protocol"]
    protocol: Annotated[str, Field(min_length=1, max_length=100)] | None = None
    spec: dict[str, JsonValue] | None = None
    subject_id: _Id | None = None
    session_id: _Id | None = None

    @model_validator(mode="after")
    def _exactly_one_source(self) -> StartProtocolCommand:
        if self.session_id is not None and self.protocol is None and self.spec is None:
            return self  # the session's own protocol (from the backend's assignment)
        if (self.protocol is None) == (self.spec is None):
            raise PydanticCustomError(
                "one_of", "give exactly one of protocol (a name) or spec", {"field": "protocol"}
            )
        return self


class PauseCommand(_Message):
    type: Literal["pause"]


class ResumeCommand(_Message):
    type: Literal["resume"]


class StopCommand(_Message):
    """Stop the protocol; the task in progress is kept and marked as cut short."""

    type: Literal["stop"]


class SetModeCommand(_Message):
    """Training mode for free practice / the next phase (SPEC §4)."""

    type: Literal["set_mode"]
    mode: Mode
    direction: Direction
    pattern: Pattern


#: Bounds of interactive limb input (beyond any human range on this rig).
LIMB_POSITION_MAX_DEG = 360.0
LIMB_VELOCITY_MAX_DPS = 1000.0


class LimbInputCommand(_Message):
    """Interactive simulator: the browser drives the simulated active limb
    (``side`` omitted: the active side given by the control direction)."""

    type: Literal["limb_input"]
    position_deg: (
        Annotated[float, Field(ge=-LIMB_POSITION_MAX_DEG, le=LIMB_POSITION_MAX_DEG)] | None
    ) = None
    velocity_dps: (
        Annotated[float, Field(ge=-LIMB_VELOCITY_MAX_DPS, le=LIMB_VELOCITY_MAX_DPS)] | None
    ) = None
    side: _Side | None = None

    @model_validator(mode="after")
    def _exactly_one_input(self) -> LimbInputCommand:
        if (self.position_deg is None) == (self.velocity_dps is None):
            raise PydanticCustomError(
                "one_of",
                "give exactly one of position_deg or velocity_dps",
                {"field": "position_deg"},
            )
        return self


class SetDriverCommand(_Message):
    """Simulator only: who moves the active limb — the virtual subject or the browser.

    ``limb_input`` also hands the limb to the browser; this switches it back.
    """

    type: Literal["set_driver"]
    driver: Literal["virtual", "browser"]


class PingCommand(_Message):
    """Liveness / round-trip check; answered with ``pong`` echoing id and t."""

    type: Literal["ping"]
    id: Annotated[int, Field(ge=0, le=2**53)] | _Id | None = None
    t: float | None = None  # client clock, echoed


class RenewCommand(_Message):
    """A fresh ticket from the backend (``POST /api/v1/gateway/tickets``) for this
    connection: same user, this gateway. Sent before the current one expires; a socket
    whose ticket expires un-renewed is closed (4401). Ignored in development mode."""

    type: Literal["renew"]
    ticket: Annotated[str, Field(min_length=1, max_length=2048)]


class RomCheckStartCommand(_Message):
    """Start a range-of-motion check of one handle (therapist only, no protocol running).

    ``side``: ``left`` is terminal 1, ``right`` terminal 2. ``method``: ``passive``, the
    therapist moves the subject's limb to each end; ``active``, the subject does. The
    mirroring loop is open for the check (relay open, bridge off: neither handle is
    driven) and the rig's hard position limits stay in force.
    """

    type: Literal["rom_check_start"]
    side: RomSide
    method: RomMethod


class RomCheckCaptureCommand(_Message):
    """End the running check and take its extremes (refused, naming the field, when
    they span less than the minimum or leave the rig's limits; the check goes on)."""

    type: Literal["rom_check_capture"]


class RomCheckCancelCommand(_Message):
    """Abandon the running check (nothing is captured)."""

    type: Literal["rom_check_cancel"]


ClientMessage: TypeAlias = Annotated[
    EstopCommand
    | ResetCommand
    | StartProtocolCommand
    | PauseCommand
    | ResumeCommand
    | StopCommand
    | SetModeCommand
    | LimbInputCommand
    | SetDriverCommand
    | PingCommand
    | RenewCommand
    | RomCheckStartCommand
    | RomCheckCaptureCommand
    | RomCheckCancelCommand,
    Field(discriminator="type"),
]

_CLIENT_ADAPTER: TypeAdapter[ClientMessage] = TypeAdapter(ClientMessage)


class ProtocolError(ValueError):
    """A client message that is not valid. ``field`` names the offending
    top-level field (e.g. ``"spec"`` or ``"position_deg"``),
    ``"type"`` for a missing or unknown type, None for the message as a whole.
    ``command`` is the message's type when it was recognised."""

    def __init__(self, message: str, field: str | None = None, command: str | None = None):
        super().__init__(message if field is None else f"{field}: {message}")
        self.message = message
        self.field = field
        self.command = command

    def to_message(self) -> ErrorMessage:
        return ErrorMessage(
            type="error", message=self.message, field=self.field, command=self.command
        )


def _error_from_validation(exc: ValidationError) -> ProtocolError:
    err = exc.errors(include_url=False)[0]
    kind = err["type"]
    loc = err["loc"]
    if kind == "json_invalid":
        return ProtocolError(f"malformed JSON: {err['msg'].removeprefix('Invalid JSON: ')}")
    if not loc and kind in ("dict_type", "model_type", "model_attributes_type"):
        return ProtocolError("a message must be a JSON object")
    if kind == "union_tag_not_found":
        return ProtocolError("missing message type", "type")
    if kind == "union_tag_invalid":
        tag = (err.get("ctx") or {}).get("tag")
        return ProtocolError(f"unknown message type {tag!r}", "type")
    command = str(loc[0]) if loc else None
    ctx = err.get("ctx") or {}
    # Client messages are flat, so the top-level field is the useful name;
    # deeper loc entries are union-member labels ("constrained-int", ...).
    field = str(loc[1]) if len(loc) > 1 else ctx.get("field")
    return ProtocolError(str(err["msg"]), field, command)


def parse_client_message(text: str | bytes) -> ClientMessage:
    """Validate one websocket message from a browser.

    Raises :class:`ProtocolError` for a message over
    :data:`MAX_CLIENT_MESSAGE_BYTES`, bytes that are not UTF-8, malformed JSON,
    a non-object, a missing/unknown ``type``, unknown fields, wrong field types
    or out-of-range values.
    """
    limit = MAX_CLIENT_MESSAGE_BYTES
    if isinstance(text, str):
        # Cheap bound first: a str of n chars is n..4n bytes in UTF-8.
        if len(text) > limit or (
            len(text) * 4 > limit and len(text.encode("utf-8", "surrogatepass")) > limit
        ):
            raise ProtocolError(f"message larger than {limit} bytes")
    else:
        if len(text) > limit:
            raise ProtocolError(f"message larger than {limit} bytes")
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError:
            raise ProtocolError("message is not valid UTF-8") from None
    try:
        return _CLIENT_ADAPTER.validate_json(text)
    except ValidationError as exc:
        raise _error_from_validation(exc) from None


# =========================================================================
# server → client
# =========================================================================


class HelloMessage(_Message):
    """First message on every connection."""

    type: Literal["hello"] = "hello"
    schema_version: int = SCHEMA_VERSION
    rig: RigKind
    gateway_version: str
    auth: AuthMode
    sample_rate_hz: int = SAMPLE_RATE_HZ
    batch_hz: float = 50.0
    channels: tuple[str, ...] = SAMPLE_CHANNELS


class SamplesMessage(_Message):
    """One batch of consecutive 1 kHz samples (written by the gateway's
    ``encode_samples`` on the hot path; this model documents and validates the shape).

    ``seq`` counts batches per connection (a gap means batches were dropped
    for this slow client); ``dropped`` is the number of samples this client
    lost just before this batch. ``t`` in s (gateway clock), angles in °,
    rates in °/s, ``duty`` in [−1, 1]; null where not available.
    """

    type: Literal["samples"] = "samples"
    seq: _Count
    t: list[float]
    theta_1: list[float | None]
    theta_2: list[float | None]
    theta_ref: list[float | None]
    theta_upper: list[float | None]
    theta_lower: list[float | None]
    omega_1: list[float | None]
    omega_2: list[float | None]
    duty: list[float | None]
    dropped: _Count = 0

    @model_validator(mode="after")
    def _equal_lengths(self) -> SamplesMessage:
        n = len(self.t)
        for name in SAMPLE_CHANNELS[1:]:
            if len(getattr(self, name)) != n:
                raise PydanticCustomError(
                    "length", "every channel must have as many samples as t", {"field": name}
                )
        return self


class ProtocolStatus(_Message):
    """Protocol runner progress. Indices are 0-based; None when idle."""

    status: RunnerStatus = "idle"
    protocol: str | None = None
    phase_index: _Count | None = None
    phase_count: _Count = 0
    task_index: _Count | None = None
    task_count: _Count = 0
    attempt: _Count = 0  # attempts of the current task so far (retries below 60)
    step: StepKind = "idle"
    countdown_s: Annotated[float, Field(ge=0)] | None = None  # until the step ends
    last_score: Annotated[float, Field(ge=0, le=100)] | None = None
    #: A backend session stands behind this run (its tasks are kept and
    #: uploaded). False: a practice run without a subject, nothing is kept.
    recorded: bool = False
    session_id: _Id | None = None  # the backend session, when recorded
    #: An adaptive phase (SPEC §8): the difficulty of the running task, or of the
    #: next one once an adjustment has set it; None outside adaptive phases.
    difficulty: Difficulty | None = None
    #: The therapist's words for the last change of difficulty (a new tab sees it).
    difficulty_reason: Annotated[str, Field(max_length=1000)] | None = None


class OutboxStatus(_Message):
    """Finished tasks waiting for upload, and those the backend refused for good."""

    count: _Count = 0
    oldest_age_s: Annotated[float, Field(ge=0)] | None = None
    rejected: _Count = 0  # kept in outbox/rejected (capped; see GET /rigs/{id}/rejected)


class CommsCounters(_Message):
    """Serial link health (all zero with the simulator)."""

    frames: _Count = 0
    crc_errors: _Count = 0
    framing_errors: _Count = 0
    oversize: _Count = 0
    unknown_type: _Count = 0
    seq_gaps: _Count = 0
    frames_lost: _Count = 0
    stale: _Count = 0


class LoopHealth(_Message):
    """Real-time loop health since the gateway started."""

    ticks: _Count = 0
    overruns: _Count = 0
    lateness_p99_ms: Annotated[float, Field(ge=0)] | None = None
    comms: CommsCounters = CommsCounters()


class FaultInfo(_Message):
    """A latched fault, as carried inside ``state``."""

    reason: str
    code: str
    t: float
    detail: str | None = None


class StateMessage(_Message):
    """Slow-changing state, sent on change and at least every second."""

    type: Literal["state"] = "state"
    t: float
    rig_state: RigLifecycle
    fault: FaultInfo | None = None  # the latched fault, until reset
    #: Every fault since the last reset, in order; the first is ``fault``, later
    #: ones were reported while it stayed latched.
    faults: Annotated[list[FaultInfo], Field(max_length=64)] = []
    master: _Side | None = None
    mode: Mode | None = None
    direction: Direction | None = None
    pattern: Pattern | None = None
    #: Who moves the simulated active limb: the virtual subject or the browser's
    #: ``limb_input``; None on a real rig. Every client shows this one value, so a
    #: newly opened tab never contradicts the rig (issue 13: it showed "virtual"
    #: while the gateway kept the last tab's "browser").
    driver: Literal["virtual", "browser"] | None = None
    protocol: ProtocolStatus = ProtocolStatus()
    outbox: OutboxStatus = OutboxStatus()
    loop: LoopHealth = LoopHealth()


class EventMessage(_Message):
    """Something happened at time ``t`` (gateway clock, same as samples' t)."""

    type: Literal["event"] = "event"
    event: EventKind
    t: float
    phase_index: _Count | None = None
    task_index: _Count | None = None
    attempt: _Count | None = None
    score: Annotated[float, Field(ge=0, le=100)] | None = None
    passed: bool | None = None
    duration_s: Annotated[float, Field(ge=0)] | None = None
    message: Annotated[str, Field(max_length=500)] | None = None


class FaultMessage(_Message):
    """The supervisor (or the firmware) latched a fault: both handles are free."""

    type: Literal["fault"] = "fault"
    reason: str  # human-readable
    code: str  # stable machine code, e.g. "position_limit", "estop", "comms"
    t: float
    detail: str | None = None
    #: True: another fault was already latched. This one is reported and kept in
    #: ``state.faults``, but ``state.fault`` (the cause, what a reset clears) stays.
    while_latched: bool = False


class ErrorMessage(_Message):
    """A client message was rejected (see :class:`ProtocolError`)."""

    type: Literal["error"] = "error"
    message: str
    field: str | None = None
    command: str | None = None


class ReferenceMessage(_Message):
    """The running task's whole band, sent once at its start, so the view can reveal
    it with a short look-ahead (SPEC §5). Sample i is at t0 + i·dt (same clock as
    samples' t), angles in degrees; decimated to 100 Hz (the view needs no more)."""

    type: Literal["reference"] = "reference"
    t0: float
    dt: Annotated[float, Field(gt=0)]
    theta_upper: list[float]
    theta_lower: list[float]


class DifficultyMessage(_Message):
    """An adaptive phase set the next task's difficulty (SPEC §8, issue 16).

    Sent after a task's ``score`` event when the task made an adjustment.
    ``difficulty`` is what task ``task_index`` of phase ``phase_index`` will
    run at, ``previous`` what the finished task ran at (band d in °, speed v in
    °/s, peak scale s). ``reason`` is for the therapist; ``patient_message`` is
    calm and plain, for the training view. ``delta_k``: the adjustment's Δk
    ([MIAO] Eq. 15), > 0 eases.
    """

    type: Literal["difficulty"] = "difficulty"
    t: float
    phase_index: _Count
    task_index: _Count
    difficulty: Difficulty
    previous: Difficulty
    direction: DifficultyDirection
    reason: Annotated[str, Field(max_length=1000)]
    patient_message: Annotated[str, Field(max_length=200)]
    delta_k: float


class RomCheckMessage(_Message):
    """A range-of-motion check: sent when it starts, up to 10 times a second while it
    runs, and when it ends (captured, cancelled, or stopped by a fault). Angles in °:
    ``angle_deg`` the checked handle now, ``min_deg``/``max_deg`` its extremes since
    the start (null before the first sample), ``limit_min_deg``/``limit_max_deg`` the
    rig's hard limits it ran inside. ``message``: why it ended, in words."""

    type: Literal["rom_check"] = "rom_check"
    status: RomStatus
    side: RomSide
    method: RomMethod
    t: float
    angle_deg: float | None = None
    min_deg: float | None = None
    max_deg: float | None = None
    limit_min_deg: float
    limit_max_deg: float
    fault_code: str | None = None
    message: Annotated[str, Field(max_length=500)] | None = None


class PongMessage(_Message):
    """Answer to ``ping``."""

    type: Literal["pong"] = "pong"
    id: int | str | None = None
    t: float | None = None  # the client's t, echoed
    server_t: float


ServerMessage: TypeAlias = Annotated[
    HelloMessage
    | SamplesMessage
    | StateMessage
    | EventMessage
    | FaultMessage
    | ErrorMessage
    | PongMessage
    | ReferenceMessage
    | DifficultyMessage
    | RomCheckMessage,
    Field(discriminator="type"),
]

_SERVER_ADAPTER: TypeAdapter[ServerMessage] = TypeAdapter(ServerMessage)


def parse_server_message(text: str | bytes) -> ServerMessage:
    """Validate a server message (for tests and Python clients).
    Raises pydantic's ValidationError."""
    return _SERVER_ADAPTER.validate_json(text)


def encode_message(message: BaseModel) -> str:
    """JSON text of any server message model."""
    return message.model_dump_json()


def json_schemas() -> dict[str, Any]:
    """JSON Schemas of both directions, and the constants a client needs, from which
    the front end's types are generated (``python -m contracts schema``, ``make openapi``).

    ``client``: what a browser may send, as the gateway validates it (fields with a
    default may be left out). ``server``: what the gateway sends, as serialised
    (every field present). ``constants``: values, not types (a schema cannot carry
    them to TypeScript).
    """
    return {
        "schema_version": SCHEMA_VERSION,
        "client": _CLIENT_ADAPTER.json_schema(mode="validation"),
        "server": _SERVER_ADAPTER.json_schema(mode="serialization"),
        "constants": {
            "SCHEMA_VERSION": SCHEMA_VERSION,
            "MAX_CLIENT_MESSAGE_BYTES": MAX_CLIENT_MESSAGE_BYTES,
            "SAMPLE_CHANNELS": list(SAMPLE_CHANNELS),
            "NULLABLE_CHANNELS": list(NULLABLE_CHANNELS),
            "LIMB_POSITION_MAX_DEG": LIMB_POSITION_MAX_DEG,
            "LIMB_VELOCITY_MAX_DPS": LIMB_VELOCITY_MAX_DPS,
            "PROTOCOL_TEMPLATES": list(TEMPLATE_NAMES),
            "ROM_CHECK_MIN_SPAN_DEG": ROM_CHECK_MIN_SPAN_DEG,
        },
    }
