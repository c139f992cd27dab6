"""The recorded channels of a task: one name, unit and meaning per column.

This is the wire and at-rest schema shared by the gateway's recorder, the
backend's storage and exports, and docs/data-dictionary.md. Inside recordings
every channel is SI (names end in their unit); exports convert angles to
degrees with the same base names.
"""

from __future__ import annotations

from dataclasses import dataclass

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
]

RECORDING_SCHEMA_VERSION = 1
#: Every channel is recorded once per control tick (SPEC: 1 kHz).
RECORDING_RATE_HZ = 1000.0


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
