"""A task recording, the upload from gateway to backend (docs/upload-protocol.md).

One Parquet file per task: the recorded channels, one name, unit and meaning per
column (:data:`CHANNELS`), and the task's metadata as JSON under the
schema-metadata key :data:`RECORDING_METADATA_KEY` (:class:`TaskMetadata`).
The gateway's recorder writes it and validates the metadata before it is queued
for upload; the backend validates the same model on ingest, stores and exports
the channels, and docs/data-dictionary.md is generated from them. Inside
recordings every channel is SI (names end in their unit); exports convert angles
to degrees with the same base names.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pydantic import AwareDatetime, BaseModel, ConfigDict, Field

from contracts.defaults import INT32_MAX, TICK_S
from training.adjustment import AdjustmentRecord
from training.difficulty import Difficulty
from training.schemas import ControlDirection, Mode, Pattern, TaskParameters

__all__ = [
    "CHANNELS",
    "CHANNEL_NAMES",
    "EXPORT_COLUMNS",
    "RECORDING_MEDIA_TYPE",
    "RECORDING_METADATA_KEY",
    "RECORDING_RATE_HZ",
    "RECORDING_SCHEMA_VERSION",
    "REQUIRED_CHANNELS",
    "Channel",
    "TaskEvent",
    "TaskMetadata",
]

RECORDING_SCHEMA_VERSION = 1
#: Every channel is recorded once per control tick (SPEC: 1 kHz).
RECORDING_RATE_HZ = 1.0 / TICK_S


@dataclass(frozen=True)
class Channel:
    name: str  # SI name inside recordings
    unit: str
    description: str
    source: str
    required: bool = True
    export_name: str | None = None  # name in CSV/MAT exports (degrees)
    export_scale: float = 1.0  # SI value × scale = export value


_RAD_TO_DEG = 57.29577951308232

CHANNELS: tuple[Channel, ...] = (
    Channel(
        "t_s", "s", "time since task start (tick index × 1 ms)", "gateway loop", export_name="t_s"
    ),
    Channel(
        "theta_ref_rad",
        "rad",
        "reference angle θ_ref",
        "SPEC §5, [LI] Fig. 4-1",
        export_name="theta_ref_deg",
        export_scale=_RAD_TO_DEG,
    ),
    Channel(
        "omega_ref_rad_s",
        "rad/s",
        "reference velocity ω_ref",
        "SPEC §5",
        export_name="omega_ref_dps",
        export_scale=_RAD_TO_DEG,
    ),
    Channel(
        "theta_upper_rad",
        "rad",
        "upper band θ_Uref = θ_ref + d/2",
        "SPEC §5, [LI] §4.1.4",
        export_name="theta_upper_deg",
        export_scale=_RAD_TO_DEG,
    ),
    Channel(
        "theta_lower_rad",
        "rad",
        "lower band θ_Lref = θ_ref − d/2",
        "SPEC §5, [LI] §4.1.4",
        export_name="theta_lower_deg",
        export_scale=_RAD_TO_DEG,
    ),
    Channel(
        "theta_1_rad",
        "rad",
        "terminal 1 (left handle) angle from encoder counts",
        "SPEC §1.1",
        export_name="theta_1_deg",
        export_scale=_RAD_TO_DEG,
    ),
    Channel(
        "theta_2_rad",
        "rad",
        "terminal 2 (right handle) angle from encoder counts",
        "SPEC §1.1",
        export_name="theta_2_deg",
        export_scale=_RAD_TO_DEG,
    ),
    Channel(
        "omega_1_rad_s",
        "rad/s",
        "terminal 1 velocity (count difference + filter)",
        "SPEC §1.1",
        export_name="omega_1_dps",
        export_scale=_RAD_TO_DEG,
    ),
    Channel(
        "omega_2_rad_s",
        "rad/s",
        "terminal 2 velocity (count difference + filter)",
        "SPEC §1.1",
        export_name="omega_2_dps",
        export_scale=_RAD_TO_DEG,
    ),
    Channel(
        "loop_current_a",
        "A",
        "loop current i",
        "SPEC §1.1, [LI] Eq. 5",
        export_name="loop_current_a",
    ),
    Channel(
        "duty",
        "1",
        "H-bridge duty α ∈ [−1, 1] actually applied after safety",
        "SPEC §2, [LI] Eq. 14–15",
        export_name="duty",
    ),
    Channel(
        "e_sup_v",
        "V",
        "supplementary voltage e_sup = α·U_s",
        "SPEC §1.1, [LI] Eq. 29",
        export_name="e_sup_v",
    ),
    Channel(
        "torque_1_nm",
        "N·m",
        "terminal 1 transducer torque (NaN when not fitted)",
        "[LI] §3.3.4",
        required=False,
        export_name="torque_1_nm",
    ),
    Channel(
        "torque_2_nm",
        "N·m",
        "terminal 2 transducer torque (NaN when not fitted)",
        "[LI] §3.3.4",
        required=False,
        export_name="torque_2_nm",
    ),
    Channel(
        "master_side",
        "1",
        "master terminal: 1, 2, or 0 before motion onset",
        "SPEC §2, [LI] §3.2.2",
        export_name="master_side",
    ),
    Channel(
        "fault_bits",
        "1",
        "latched safety fault bits (0 = none)",
        "SPEC §3",
        export_name="fault_bits",
    ),
    Channel(
        "lateness_s",
        "s",
        "tick lateness against its deadline",
        "DESIGN §1",
        export_name="lateness_s",
    ),
)

CHANNEL_NAMES: tuple[str, ...] = tuple(c.name for c in CHANNELS)
REQUIRED_CHANNELS: tuple[str, ...] = tuple(c.name for c in CHANNELS if c.required)
EXPORT_COLUMNS: tuple[str, ...] = tuple(c.export_name or c.name for c in CHANNELS)

#: Parquet schema-metadata key holding the task's JSON metadata (docs/upload-protocol.md).
RECORDING_METADATA_KEY = "duet.task"
RECORDING_MEDIA_TYPE = "application/vnd.apache.parquet"


_UUID = r"^[0-9a-f-]{36}$"


class TaskEvent(BaseModel):
    """Something that happened during the task, at ``t_s`` since its start."""

    t_s: float = Field(allow_inf_nan=False)
    kind: str = Field(max_length=32)
    detail: dict[str, Any] = Field(default_factory=dict)


class TaskMetadata(BaseModel):
    """The 'duet.task' JSON inside a recording (docs/upload-protocol.md)."""

    model_config = ConfigDict(extra="forbid")

    schema_version: int
    task_id: str = Field(pattern=_UUID)
    session_id: str = Field(pattern=_UUID)
    phase_index: int = Field(ge=0, le=INT32_MAX)
    task_index: int = Field(ge=0, le=INT32_MAX)
    attempt: int = Field(ge=1, le=INT32_MAX)
    kind: str = Field(pattern="^(practice|task)$")
    status: str = Field(pattern="^(completed|aborted)$")
    fault_reason: str | None = Field(default=None, max_length=500)
    started_at: AwareDatetime
    mode: Mode
    direction: ControlDirection
    pattern: Pattern
    measured_side: int = Field(default=2, ge=1, le=2)
    parameters: TaskParameters
    retry_below_score: float = Field(default=60.0, ge=0, le=100)
    supply_v: float = Field(default=12.0, gt=0)
    emf_constant_v_s: float = Field(default=0.0199 * 66.0, gt=0)
    live_score: float | None = None
    events: list[TaskEvent] = Field(default_factory=list)
    # Adaptive phases only (issue 16): the difficulty this task ran at, and the
    # step computed from its metrics that set the next task's (SPEC §8).
    difficulty: Difficulty | None = None
    adjustment: AdjustmentRecord | None = None
