"""Rigs, training sessions, task attempts and uploads."""

from __future__ import annotations

from datetime import datetime
from typing import TYPE_CHECKING, Any, Literal

from pydantic import AwareDatetime, BaseModel, ConfigDict, Field, create_model, model_validator

from backend.schemas.common import Id, StrictModel
from contracts.protocols import TEMPLATE_NAMES
from training import catalogue
from training.difficulty import Difficulty
from training.schemas import ProtocolSpec

__all__ = [
    "HeartbeatIn",
    "HeartbeatOut",
    "PhaseOut",
    "PositionLimits",
    "RejectedUpload",
    "RigCreate",
    "RigCreated",
    "RigOut",
    "RigRejectedOut",
    "RigSessionCreate",
    "RigSubjectOut",
    "RigTokenIssued",
    "RigTokenOut",
    "SessionAssignment",
    "SessionCreate",
    "SessionDetail",
    "SessionOut",
    "SessionStatusIn",
    "TaskMetricsOut",
    "TaskOut",
    "TaskUploadResult",
]

SessionStatus = Literal["scheduled", "running", "paused", "completed", "aborted", "interrupted"]


class RigCreate(StrictModel):
    name: str = Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.-]+$")


class RigOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    name: str
    created_at: datetime
    last_seen_at: datetime | None
    last_status: dict[str, Any] | None
    online: bool = False


class RigCreated(RigOut):
    token: str = Field(description="Shown once; configure the gateway with DUET_RIG_TOKEN")


class RigTokenOut(BaseModel):
    """A rig's token as admins see it (never the token itself: only its digest is stored)."""

    rig_id: int
    rig_name: str
    active: bool = Field(description="False once revoked; a rotation issues a working one")
    issued_at: datetime | None = Field(description="Registration or the last rotation")
    last_used_at: datetime | None = Field(
        description="When the token last authenticated a request (updated at most once a minute)"
    )
    revoked_at: datetime | None
    assigned_subjects: int = Field(
        default=0, description="Subjects this rig may open sessions for itself"
    )


class RigTokenIssued(RigTokenOut):
    token: str = Field(
        description="The new token, shown once; the old one stopped working. Configure the "
        "gateway with DUET_RIG_TOKEN and restart it"
    )


class RigSubjectOut(BaseModel):
    """A subject assigned to a rig: the rig may open sessions for them itself."""

    rig_id: int
    subject_id: int
    subject_code: str
    assigned_at: datetime


class PositionLimits(StrictModel):
    """Per-terminal position limits in degrees (terminal 1 = left handle, 2 = right)."""

    theta_1_min_deg: float = Field(ge=-180, le=180, allow_inf_nan=False)
    theta_1_max_deg: float = Field(ge=-180, le=180, allow_inf_nan=False)
    theta_2_min_deg: float = Field(ge=-180, le=180, allow_inf_nan=False)
    theta_2_max_deg: float = Field(ge=-180, le=180, allow_inf_nan=False)

    @model_validator(mode="after")
    def _ordered(self) -> PositionLimits:
        for side in (1, 2):
            if getattr(self, f"theta_{side}_min_deg") >= getattr(self, f"theta_{side}_max_deg"):
                raise ValueError(f"theta_{side}_min_deg must be below theta_{side}_max_deg")
        return self


def _exactly_one(a: str, a_type: str, b: str, b_type: str) -> dict[str, Any]:
    """JSON Schema for "exactly one of a and b, not null" (the model validator's rule)."""
    return {
        "oneOf": [
            {"required": [a], "properties": {a: {"type": a_type}}},
            {"required": [b], "properties": {b: {"type": b_type}}},
        ]
    }


#: The OpenAPI schema states the cross-field rule the validators enforce.
ONE_PROTOCOL = _exactly_one("protocol_name", "string", "protocol", "object")
ONE_SUBJECT = _exactly_one("subject_code", "string", "subject_id", "integer")
#: protocol_name names a built-in template.
TEMPLATE_ENUM: dict[str, Any] = {"enum": [*TEMPLATE_NAMES, None]}


class SessionCreate(StrictModel):
    """Exactly one of ``protocol_name`` and ``protocol`` (422 naming the body otherwise)."""

    model_config = ConfigDict(json_schema_extra=ONE_PROTOCOL)

    subject_id: Id
    rig_id: Id
    protocol_name: str | None = Field(
        default=None,
        description="A built-in template (training.protocol.TEMPLATES)",
        json_schema_extra=TEMPLATE_ENUM,
    )
    protocol: ProtocolSpec | None = Field(default=None, description="A custom protocol")
    position_limits: PositionLimits | None = Field(
        default=None, description="Defaults to the subject's range of motion"
    )
    notes: str | None = Field(default=None, max_length=4000)

    @model_validator(mode="after")
    def _one_protocol(self) -> SessionCreate:
        if (self.protocol_name is None) == (self.protocol is None):
            raise ValueError("give exactly one of protocol_name or protocol")
        return self


class SessionOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: str
    subject_id: int
    rig_id: int
    protocol_name: str
    status: SessionStatus
    position_limits: dict[str, float]
    created_at: datetime
    started_at: datetime | None
    ended_at: datetime | None
    interrupted_at: datetime | None = Field(
        default=None,
        description="When its gateway went silent (or said it restarted) during the session",
    )
    status_reason: str | None = Field(
        default=None, description="Why the session was aborted or interrupted"
    )
    notes: str | None
    task_count: int = 0
    mean_score: float | None = None


class _TaskMetrics(BaseModel):
    """A task's metrics, one field per entry of the metric catalogue (training/catalogue.py),
    null when undefined for the task."""


if TYPE_CHECKING:
    TaskMetricsOut = _TaskMetrics
else:
    TaskMetricsOut = create_model(
        "TaskMetricsOut",
        __base__=_TaskMetrics,
        **{
            m.key: (
                float | None,
                Field(description=f"{m.title}, {m.unit}: {m.definition} ({m.source})"),
            )
            for m in catalogue.METRICS
        },
    )


class TaskOut(BaseModel):
    id: str
    session_id: str
    phase_index: int
    task_index: int
    attempt: int
    kind: Literal["practice", "task"]
    status: Literal["completed", "aborted"]
    fault_reason: str | None
    mode: str
    direction: str
    pattern: str
    measured_side: int
    parameters: dict[str, Any]
    started_at: datetime
    duration_s: float
    sample_count: int
    passed: bool | None
    metrics: TaskMetricsOut
    metrics_error: str | None
    events: list[dict[str, Any]]
    sha256: str


class PhaseOut(BaseModel):
    phase_index: int
    name: str
    mode: str
    direction: str
    pattern: str
    task_count: int
    tasks: list[TaskOut]


class SessionDetail(SessionOut):
    protocol: dict[str, Any]
    phases: list[PhaseOut]


class SessionAssignment(BaseModel):
    """What the gateway needs to run a session, and nothing more (issue 14 item 2).

    No subject code, impaired side or range-of-motion record: the controller needs
    only the session's id, its protocol and the envelope it must enforce.
    """

    session_id: str
    protocol: dict[str, Any]
    position_limits: dict[str, float] = Field(
        description="The envelope to enforce, theta_{1,2}_{min,max}_deg: the session's limits "
        "(rig ∩ the subject's range of motion ∩ the therapist's limits when scheduled) "
        "narrowed by the subject's range of motion as recorded now. The gateway intersects "
        "it with its own hard limits; it only ever narrows."
    )
    start_difficulty: dict[str, Difficulty] = Field(
        default_factory=dict,
        description="Where each adaptive phase starts, by phase name: the difficulty the "
        "subject last reached in it (band_width_deg, speed_dps, peak_scale), held inside "
        "this protocol's bounds. A phase not listed starts as the protocol is written "
        "(first session, or the therapist reset the difficulty).",
    )


#: Newest rejected uploads a heartbeat carries (the count and bytes cover all of them).
MAX_REJECTED_LISTED = 50


class RejectedUpload(StrictModel):
    """A finished task the backend refused for good; the gateway keeps it in outbox/rejected."""

    task_id: str = Field(max_length=64)
    session_id: str | None = Field(default=None, max_length=64)
    reason: str = Field(max_length=500, description="The backend's answer, e.g. '404: ...'")
    rejected_at: datetime
    # strict: JSON true/false is not a size (pydantic's lax mode reads them as 1/0).
    size_bytes: int = Field(ge=0, strict=True)


class HeartbeatIn(StrictModel):
    gateway_version: str = Field(max_length=32)
    rig_state: str = Field(max_length=32)
    outbox_count: int = Field(ge=0, strict=True)
    outbox_oldest_s: float | None = Field(default=None, ge=0)
    active_session_id: str | None = Field(default=None, max_length=36)
    detail: dict[str, Any] = Field(default_factory=dict)
    rejected_count: int = Field(
        default=0, ge=0, strict=True, description="Uploads kept in outbox/rejected"
    )
    rejected_bytes: int = Field(default=0, ge=0, strict=True)
    rejected_evicted: int = Field(
        default=0,
        ge=0,
        strict=True,
        description="Oldest rejected uploads deleted to stay under the cap",
    )
    rejected: list[RejectedUpload] = Field(
        default_factory=list, max_length=MAX_REJECTED_LISTED, description="Newest first"
    )


class RigRejectedOut(BaseModel):
    """What the rig's gateway last reported about the uploads the backend refused."""

    rig_id: int
    rig_name: str
    reported_at: datetime | None = Field(description="The heartbeat that carried this list")
    count: int
    bytes: int
    evicted: int
    items: list[RejectedUpload] = Field(description="Newest first, at most 50")


class HeartbeatOut(BaseModel):
    server_time: datetime
    assignment: SessionAssignment | None


class RigSessionCreate(StrictModel):
    """A rig scheduling its own session (batch simulation, research scripts).

    Exactly one of ``subject_code`` and ``subject_id``, and exactly one of
    ``protocol_name`` and ``protocol`` (422 naming the body otherwise)."""

    model_config = ConfigDict(json_schema_extra={"allOf": [ONE_SUBJECT, ONE_PROTOCOL]})

    subject_code: str | None = Field(default=None, min_length=1, max_length=32)
    subject_id: Id | None = Field(
        default=None,
        description="Instead of subject_code: a console start naming a subject (always recorded)",
    )
    protocol_name: str | None = Field(default=None, json_schema_extra=TEMPLATE_ENUM)
    protocol: ProtocolSpec | None = None
    notes: str | None = Field(default=None, max_length=4000)

    @model_validator(mode="after")
    def _one_protocol(self) -> RigSessionCreate:
        if (self.protocol_name is None) == (self.protocol is None):
            raise ValueError("give exactly one of protocol_name or protocol")
        if (self.subject_code is None) == (self.subject_id is None):
            raise ValueError("give exactly one of subject_code or subject_id")
        return self


class SessionStatusIn(StrictModel):
    status: Literal["running", "paused", "completed", "aborted", "interrupted"]
    reason: str | None = Field(default=None, max_length=500)
    #: The rig's time of the change. A fast simulated run stamps its tasks in
    #: simulated time, so its start and end must follow the same clock or the
    #: report would end the session before its last task (issue 13 item 9).
    at: AwareDatetime | None = Field(
        default=None,
        description=(
            "When the rig saw the change (UTC, with offset); omitted: when the backend "
            "receives the report. Must lie between the session's creation and now, each "
            "widened by DUET_UPLOAD_CLOCK_SKEW_S."
        ),
    )


class TaskUploadResult(BaseModel):
    task_id: str
    sha256: str
    score: float | None
    passed: bool | None
    metrics_error: str | None
    replayed: bool = Field(description="True when this key was already stored with this body")
