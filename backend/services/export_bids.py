"""A session, or a subject's sessions, as a BIDS-Motion dataset (BIDS 1.10, motion datatype).

Layout (one tracking system, ``tracksys-duet``: the rig's two handle encoders)::

    dataset_description.json  README  participants.tsv  participants.json
    sub-<code>/sub-<code>_sessions.tsv
    sub-<code>/ses-<NN>/sub-<code>_ses-<NN>_scans.tsv
    sub-<code>/ses-<NN>/motion/sub-…_task-<label>_tracksys-duet_run-<attempt>_motion.tsv
                                 …_motion.json  …_channels.tsv  …_events.tsv

``<code>`` is the subject's pseudonymous code with everything but letters and
digits removed (BIDS labels are alphanumeric), ``<NN>`` the session's number
among the subject's sessions (the same in a session's and in the subject's
export), ``<label>`` the protocol position (``p0task1``, ``p1practice0``) and
the run the attempt. Channels are the motion channels of ``export_motion`` in
export units (deg, deg/s), after a LATENCY channel with the sample time. Nothing
about the person but the code leaves: participants.tsv has participant_id only.

A dataset with no recordings (a subject without sessions, sessions without
uploads) is still a valid dataset: its README and dataset_description say why
it is empty.
"""

from __future__ import annotations

import io
import json
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from datetime import UTC, datetime

import pyarrow as pa
import pyarrow.csv as pacsv
from sqlalchemy.orm import Session

from backend.db.models import TaskAttempt, TrainingSession
from backend.db.repositories.sessions import SessionRepository, TaskRepository
from backend.recordings.parquet import TaskRecording, parse_recording
from backend.services.export_motion import RATE_HZ, MotionColumn, motion_columns, task_events
from backend.services.sessions import get_session
from backend.services.subjects import get_subject

__all__ = [
    "BIDS_VERSION",
    "TRACKSYS",
    "BidsPlan",
    "BidsSession",
    "bids_entries",
    "bids_label",
    "session_bids_plan",
    "subject_bids_plan",
]

BIDS_VERSION = "1.10.0"
TRACKSYS = "duet"
_TRACKING_SYSTEM = (
    "Duet bimanual rehabilitation rig: two handles on one axle each, angles from "
    "incremental encoder counts, velocities from count differences and a filter, "
    "sampled once per 1 ms control tick; reference and band are the task's targets."
)


def bids_label(text: str, fallback: str) -> str:
    """A BIDS label (letters and digits only) from free text."""
    return re.sub(r"[^A-Za-z0-9]", "", text) or fallback


@dataclass(frozen=True)
class BidsTask:
    task_id: str
    label: str  # task-<label>
    run: int  # the attempt
    kind: str
    status: str
    started_at: datetime
    mode: str
    direction: str
    pattern: str
    parameters: dict[str, object]


@dataclass(frozen=True)
class BidsSession:
    label: str  # ses-<label>
    session_id: str
    protocol_name: str
    started_at: datetime | None
    tasks: list[BidsTask] = field(default_factory=list)


@dataclass(frozen=True)
class BidsPlan:
    """What the dataset holds, planned in the request's transaction; recordings load later."""

    subject_code: str
    subject_label: str
    sessions: list[BidsSession]
    scope: str  # "session <id>" or "subject <code>", for the README


def _task(task: TaskAttempt) -> BidsTask:
    return BidsTask(
        task_id=task.id,
        label=f"p{task.phase_index}{bids_label(task.kind, 'task')}{task.task_index}",
        run=task.attempt,
        kind=task.kind,
        status=task.status,
        started_at=task.started_at,
        mode=task.mode,
        direction=task.direction,
        pattern=task.pattern,
        parameters=dict(task.parameters),
    )


def _session(
    number: int, training_session: TrainingSession, tasks: list[TaskAttempt]
) -> BidsSession:
    return BidsSession(
        label=f"{number:02d}",
        session_id=training_session.id,
        protocol_name=training_session.protocol_name,
        started_at=training_session.started_at or training_session.created_at,
        tasks=[_task(t) for t in tasks],
    )


def session_bids_plan(db: Session, session_id: str) -> BidsPlan:
    """One session (404 if unknown), numbered as in its subject's export."""
    training_session = get_session(db, session_id)
    subject = get_subject(db, training_session.subject_id)
    ids = [s.id for s in SessionRepository(db).for_subject(subject.id)]
    number = ids.index(session_id) + 1 if session_id in ids else 1
    tasks = TaskRepository(db).for_session(session_id)
    return BidsPlan(
        subject_code=subject.code,
        subject_label=bids_label(subject.code, f"{subject.id}"),
        sessions=[_session(number, training_session, tasks)],
        scope=f"session {session_id} of subject {subject.code}",
    )


def subject_bids_plan(db: Session, subject_id: int) -> BidsPlan:
    """Every session of the subject (404 if the subject is unknown; none is fine)."""
    subject = get_subject(db, subject_id)
    tasks = TaskRepository(db)
    sessions = [
        _session(i, s, tasks.for_session(s.id))
        for i, s in enumerate(SessionRepository(db).for_subject(subject_id), start=1)
    ]
    return BidsPlan(
        subject_code=subject.code,
        subject_label=bids_label(subject.code, f"{subject.id}"),
        sessions=sessions,
        scope=f"every session of subject {subject.code}",
    )


# --------------------------------------------------------------------------- rendering


def _tsv(header: list[str], rows: list[list[str]]) -> bytes:
    """A small TSV (BIDS: tab-separated, a missing value is n/a; no tab or newline in a cell)."""

    def cell(value: str) -> str:
        return re.sub(r"[\t\r\n]", " ", value) if value != "" else "n/a"

    lines = ["\t".join(header), *("\t".join(cell(v) for v in row) for row in rows)]
    return ("\n".join(lines) + "\n").encode()


def _json(value: object) -> bytes:
    return (json.dumps(value, indent=2, sort_keys=False) + "\n").encode()


def _bids_time(moment: datetime) -> str:
    """BIDS date-time: ISO 8601 in UTC, fractional seconds kept (they synchronise systems)."""
    return moment.astimezone(UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def _number(value: float) -> str:
    return repr(float(value))


def motion_tsv(recording: TaskRecording, columns: list[MotionColumn]) -> bytes:
    """The samples, no header (BIDS-Motion): LATENCY then the channels, shortest round-trip
    decimals (Arrow's writer), so a reader gets back exactly the exported float64."""
    arrays = [pa.array(recording.columns["t_s"]), *(pa.array(c.values) for c in columns)]
    table = pa.Table.from_arrays(arrays, names=[f"c{i}" for i in range(len(arrays))])
    sink = io.BytesIO()
    pacsv.write_csv(
        table,
        sink,
        write_options=pacsv.WriteOptions(
            include_header=False, delimiter="\t", quoting_style="none"
        ),
    )
    return sink.getvalue()


def channels_tsv(columns: list[MotionColumn]) -> bytes:
    header = ["name", "component", "type", "tracked_point", "units", "description"]
    rows = [["t_s", "n/a", "LATENCY", "n/a", "s", "time since the task's first sample"]]
    rows += [
        [
            c.label,
            c.spec.component,
            c.spec.bids_type,
            c.spec.tracked_point,
            c.unit,
            c.spec.channel.description
            + (" (from encoder counts, not a gyrometer)" if c.spec.bids_type == "GYRO" else ""),
        ]
        for c in columns
    ]
    return _tsv(header, rows)


def motion_json(
    task: BidsTask, session: BidsSession, recording: TaskRecording, columns: list[MotionColumn]
) -> bytes:
    counts: dict[str, int] = {"LATENCYChannelCount": 1}
    for c in columns:
        key = f"{c.spec.bids_type}ChannelCount"
        counts[key] = counts.get(key, 0) + 1
    params = ", ".join(f"{k}={v}" for k, v in sorted(task.parameters.items()))
    return _json(
        {
            "TaskName": task.label,
            "TaskDescription": (
                f"Protocol {session.protocol_name}: {task.kind} {task.label} attempt {task.run}, "
                f"{task.mode} {task.direction} {task.pattern} ({params}); {task.status}."
            ),
            "SamplingFrequency": RATE_HZ,
            # The legacy validator's motion.json schema allows no other keys: the longer
            # description of the tracking system is in the README.
            "TrackingSystemName": "Duet rig handle encoders",
            "Manufacturer": "Duet",
            "ManufacturersModelName": "Duet bimanual rig",
            "SoftwareVersions": "Duet",
            "DeviceSerialNumber": "n/a",
            "SoftwareFilters": {
                "velocity": {
                    "Description": "encoder count difference per tick, then a low-pass filter"
                }
            },
            "RecordingDuration": recording.n_samples / RATE_HZ,
            "MotionChannelCount": len(columns) + 1,
            "TrackedPointsCount": len({c.spec.tracked_point for c in columns}),
            **counts,
            "MissingValues": "n/a",
            "SubjectArtefactDescription": "n/a",
        }
    )


def events_tsv(recording: TaskRecording) -> bytes:
    rows = [[_number(e.t_s), "0", e.kind, e.detail] for e in task_events(recording)]
    return _tsv(["onset", "duration", "trial_type", "value"], rows)


def _readme(plan: BidsPlan, recordings: int) -> bytes:
    lines = [
        "# Duet BIDS-Motion export",
        "",
        f"Recordings of {plan.scope}, exported by Duet as BIDS {BIDS_VERSION} (motion datatype).",
        f"One tracking system (tracksys-{TRACKSYS}): {_TRACKING_SYSTEM}",
        "Angles are in degrees, velocities in degrees per second; see each *_channels.tsv.",
        "Velocities are typed GYRO (rotation rate about the handle axle, component z):",
        "BIDS-Motion has no joint angular velocity type; they come from encoder counts.",
        "task-<label> is the protocol position (p<phase><kind><index>), run-<n> the attempt.",
        "participants.tsv holds the pseudonymous subject code only.",
        "",
    ]
    if recordings == 0:
        lines += [f"This dataset is empty: {_empty_reason(plan)}", ""]
    return "\n".join(lines).encode()


def _empty_reason(plan: BidsPlan) -> str:
    if not plan.sessions:
        return f"subject {plan.subject_code} has no sessions."
    return f"no task recording is stored for {plan.scope}."


def _description(plan: BidsPlan, recordings: int) -> bytes:
    generated: dict[str, str] = {
        "Name": "Duet",
        "Description": "Duet backend BIDS-Motion export",
    }
    if recordings == 0:
        generated["Description"] += f"; empty dataset: {_empty_reason(plan)}"
    return _json(
        {
            "Name": f"Duet recordings: {plan.scope}",
            "BIDSVersion": BIDS_VERSION,
            "DatasetType": "raw",
            "GeneratedBy": [generated],
        }
    )


def bids_entries(
    plan: BidsPlan, load_recording: Callable[[str], bytes | None]
) -> Iterator[tuple[str, bytes]]:
    """The dataset's files for ``exports.stream_zip``; recordings load one at a time.

    ``load_recording`` opens and closes its own transaction (as for the session ZIP).
    A task whose recording is missing is left out; a session with none is left out.
    """
    sub = f"sub-{plan.subject_label}"
    sessions_rows: list[list[str]] = []
    total = 0
    for session in plan.sessions:
        ses = f"ses-{session.label}"
        scans: list[list[str]] = []
        for task in session.tasks:
            content = load_recording(task.task_id)
            if content is None:
                continue
            recording = parse_recording(content)
            columns = motion_columns(recording)
            stem = f"{sub}_{ses}_task-{task.label}_tracksys-{TRACKSYS}_run-{task.run}"
            folder = f"{sub}/{ses}/motion/"
            yield f"{folder}{stem}_motion.tsv", motion_tsv(recording, columns)
            yield f"{folder}{stem}_motion.json", motion_json(task, session, recording, columns)
            yield f"{folder}{stem}_channels.tsv", channels_tsv(columns)
            yield f"{folder}{stem}_events.tsv", events_tsv(recording)
            scans.append([f"motion/{stem}_motion.tsv", _bids_time(task.started_at)])
        if scans:
            total += len(scans)
            yield f"{sub}/{ses}/{sub}_{ses}_scans.tsv", _tsv(["filename", "acq_time"], scans)
            started = _bids_time(session.started_at) if session.started_at else ""
            sessions_rows.append([ses, started, session.session_id])
    if sessions_rows:
        yield (
            f"{sub}/{sub}_sessions.tsv",
            _tsv(["session_id", "acq_time", "duet_session_id"], sessions_rows),
        )
        yield (
            f"{sub}/{sub}_sessions.json",
            _json({"duet_session_id": {"Description": "The session's id in Duet (its UUID)."}}),
        )
    yield (
        "events.json",
        _json(
            {
                "trial_type": {
                    "Description": "The protocol event (task_start, beep, task_abort, task_end…)."
                },
                "value": {"Description": "The event's detail as compact JSON (n/a when none)."},
            }
        ),
    )
    participants = [[sub]] if total else []
    yield "participants.tsv", _tsv(["participant_id"], participants)
    yield (
        "participants.json",
        _json(
            {
                "participant_id": {
                    "Description": "sub- and the pseudonymous subject code (letters and digits)."
                }
            }
        ),
    )
    yield "README", _readme(plan, total)
    yield "dataset_description.json", _description(plan, total)
