"""What the interoperability exports (BIDS-Motion, C3D) carry of a task recording.

Both formats take the same channels, in the same order and edge units, from one
place: the motion channels below, converted by ``contracts.recording``'s
``export_name``/``export_scale`` (degrees, °/s; SI inside recordings). Optional
channels the rig does not have (torques, all NaN) are left out, as in every
other export. The protocol's events are the recording's own events plus the
task's end, so a reader sees where the task stopped and how.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from backend.recordings.parquet import TaskRecording
from contracts.recording import CHANNELS, RECORDING_RATE_HZ, Channel

__all__ = [
    "MOTION_CHANNELS",
    "MotionChannel",
    "MotionColumn",
    "MotionEvent",
    "ascii_unit",
    "motion_columns",
    "task_events",
]

_BY_NAME = {c.name: c for c in CHANNELS}


@dataclass(frozen=True)
class MotionChannel:
    """A recorded channel as a motion channel: where it is and what kind of quantity.

    ``bids_type`` is from BIDS-Motion's restricted list. BIDS has no "angular velocity"
    type (the issue's ANGVEL is not in the schema, and the validator refuses it): a
    handle's velocity is the rate of rotation about its axle, which BIDS-Motion spells
    GYRO with a component (here ``z``, the axle), so it is written as GYRO and its
    description says it comes from encoder counts, not from a gyrometer. Reference and
    band are targets, not measurements: MISC.
    """

    name: str  # SI name in contracts.recording
    tracked_point: str
    bids_type: str
    component: str

    @property
    def channel(self) -> Channel:
        return _BY_NAME[self.name]


MOTION_CHANNELS: tuple[MotionChannel, ...] = (
    MotionChannel("theta_1_rad", "left_handle", "JNTANG", "n/a"),
    MotionChannel("theta_2_rad", "right_handle", "JNTANG", "n/a"),
    MotionChannel("omega_1_rad_s", "left_handle", "GYRO", "z"),
    MotionChannel("omega_2_rad_s", "right_handle", "GYRO", "z"),
    MotionChannel("theta_ref_rad", "reference", "MISC", "n/a"),
    MotionChannel("omega_ref_rad_s", "reference", "MISC", "n/a"),
    MotionChannel("theta_upper_rad", "band_upper", "MISC", "n/a"),
    MotionChannel("theta_lower_rad", "band_lower", "MISC", "n/a"),
    MotionChannel("torque_1_nm", "left_handle", "MISC", "n/a"),
    MotionChannel("torque_2_nm", "right_handle", "MISC", "n/a"),
)


def ascii_unit(channel: Channel) -> str:
    """The channel's export unit in ASCII (C3D strings are ASCII; BIDS units are CMIXF,
    where a product is written with a dot): rad → deg when the export converts it."""
    unit = channel.unit.replace("rad", "deg") if channel.export_scale != 1.0 else channel.unit
    return unit.replace("·", ".")


@dataclass(frozen=True)
class MotionColumn:
    spec: MotionChannel
    label: str  # export name, e.g. theta_1_deg
    unit: str
    values: np.ndarray  # export units


def motion_columns(recording: TaskRecording) -> list[MotionColumn]:
    """The task's motion channels in export units, in MOTION_CHANNELS order."""
    out = []
    for spec in MOTION_CHANNELS:
        channel = spec.channel
        values = recording.columns.get(channel.name)
        if values is None or (not channel.required and bool(np.isnan(values).all())):
            continue  # not fitted on this rig (e.g. no torque transducers)
        out.append(
            MotionColumn(
                spec=spec,
                label=channel.export_name or channel.name,
                unit=ascii_unit(channel),
                values=values * channel.export_scale,
            )
        )
    return out


@dataclass(frozen=True)
class MotionEvent:
    t_s: float  # since the task's first sample
    kind: str
    detail: str  # compact JSON of the event's detail ("" when none)


def task_events(recording: TaskRecording) -> list[MotionEvent]:
    """The recording's events in time order, then ``task_end`` at its last sample."""
    events = [
        MotionEvent(
            float(e.get("t_s", 0.0)),
            str(e.get("kind", "event")),
            json.dumps(e["detail"], sort_keys=True, separators=(",", ":"))
            if e.get("detail")
            else "",
        )
        for e in recording.metadata.get("events") or []
        if isinstance(e, dict)
    ]
    events.sort(key=lambda e: e.t_s)
    t = recording.columns["t_s"]
    end_detail = {"status": recording.metadata.get("status")}
    if recording.metadata.get("fault_reason"):
        end_detail["fault_reason"] = recording.metadata["fault_reason"]
    events.append(
        MotionEvent(
            float(t[-1]) if len(t) else 0.0,
            "task_end",
            json.dumps(end_detail, sort_keys=True, separators=(",", ":")),
        )
    )
    return events


#: Every recording is sampled once per control tick.
RATE_HZ = RECORDING_RATE_HZ
