"""A task recording as a C3D file (ezc3d), for biomechanics tools (Visual3D, Mokka, OpenSim…).

One file per task: no 3-D points; the motion channels (``export_motion``) as
analog channels at the recording's 1 kHz, labels and units in ANALOG:LABELS and
ANALOG:UNITS (scale 1, offset 0: the stored numbers are the values), the
protocol's events in the EVENT group, and who/what in SUBJECTS and a DUET group.
C3D stores analog samples as 32-bit floats: a value reads back within one part in
10⁷ of the recording (the test's bound).
"""

from __future__ import annotations

import os
import tempfile

import ezc3d
import numpy as np

from backend.recordings.parquet import TaskRecording
from backend.services.export_motion import RATE_HZ, motion_columns, task_events

__all__ = ["task_c3d"]

#: C3D parameter strings are short fixed-width ASCII fields; longer text is cut, not refused.
_MAX_TEXT = 255


def _ascii(text: str, limit: int = _MAX_TEXT) -> str:
    return text.encode("ascii", "replace").decode()[:limit]


def task_c3d(recording: TaskRecording, subject_code: str) -> bytes:
    """The task as C3D bytes (ezc3d writes to a path, so through a private temp file)."""
    columns = motion_columns(recording)
    n = recording.n_samples
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = np.array([RATE_HZ])
    c3d["parameters"]["POINT"]["LABELS"]["value"] = ()
    c3d["parameters"]["ANALOG"]["RATE"]["value"] = np.array([RATE_HZ])
    c3d["parameters"]["ANALOG"]["LABELS"]["value"] = tuple(c.label for c in columns)
    c3d["parameters"]["ANALOG"]["DESCRIPTIONS"]["value"] = tuple(
        _ascii(f"{c.spec.tracked_point}: {c.spec.channel.description}", 80) for c in columns
    )
    c3d["parameters"]["ANALOG"]["UNITS"]["value"] = tuple(c.unit for c in columns)
    c3d["data"]["points"] = np.zeros((4, 0, n))
    c3d["data"]["analogs"] = np.stack([c.values for c in columns])[np.newaxis, :, :]
    meta = recording.metadata
    c3d.add_parameter("SUBJECTS", "NAMES", [_ascii(subject_code)])
    c3d.add_parameter("SUBJECTS", "USED", 1)
    c3d.add_parameter("MANUFACTURER", "COMPANY", ["Duet"])
    c3d.add_parameter("MANUFACTURER", "SOFTWARE", ["Duet bimanual rehabilitation rig"])
    for key in ("task_id", "session_id", "kind", "status", "started_at", "mode", "direction"):
        c3d.add_parameter("DUET", key.upper(), [_ascii(str(meta.get(key, "")))])
    for key in ("phase_index", "task_index", "attempt"):
        c3d.add_parameter("DUET", key.upper(), int(meta.get(key, 0)))
    for event in task_events(recording):
        minutes, seconds = divmod(event.t_s, 60.0)
        c3d.add_event(
            [float(minutes), float(seconds)],
            context="General",
            label=_ascii(event.kind, 32),
            description=_ascii(event.detail, 80),
            subject=_ascii(subject_code, 32),
        )
    with tempfile.TemporaryDirectory(prefix="duet-c3d-") as folder:
        path = os.path.join(folder, "task.c3d")
        c3d.write(path)
        with open(path, "rb") as handle:
            return handle.read()
