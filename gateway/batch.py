"""Batch mode: run a protocol on the simulator with the virtual subject, un-paced, and upload it.

``python -m gateway run-protocol --backend URL --subject CODE --protocol quick-demo --fast``

The rig token comes from ``DUET_RIG_TOKEN`` (or ``--token``). The session is
scheduled on this rig for the subject (``POST /api/v1/rig/sessions``; the subject must be
assigned to this rig: ``python -m backend rig assign RIG CODE`` or the Rigs page), run
with the same runner, recorder, outbox and uploader as a live session, and
reported completed. Prints one JSON summary; exit code 2 on bad input.

With ``--fast`` the tasks' ``started_at`` follow simulated time from the
session's creation (see :func:`simulated_clock`), so the report's timeline reads
like a real session's.

``--sessions N`` runs N sessions of one virtual subject in a row, in process:
the subject's practice carries over (``prior_sessions``, the tasks it has done)
and so does an adaptive protocol's difficulty (session k+1 starts where
session k got to). ``--impairment`` sets how impaired the subject starts.
Each session prints one line on stderr (mean score, difficulty reached) and
the JSON summary lists every session.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import statistics
import sys
import tempfile
from collections.abc import Callable
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

from gateway.compose import build_engine, build_sim
from gateway.control.safety import SafetyLimits
from gateway.engine import SetLimits, TickEngine
from gateway.loop.scheduler import LoopMode
from gateway.rig.sim.subject import SubjectConfig
from gateway.session.backend_client import (
    BackendClient,
    PermanentUploadError,
)
from gateway.session.control import parse_start_difficulty
from gateway.session.journal import TaskJournal
from gateway.session.outbox import Outbox
from gateway.session.recording import encode_task
from gateway.session.reports import SessionReports
from gateway.session.runner import FinishedTask, ProtocolRunner
from gateway.session.uploader import Uploader
from gateway.settings import GatewaySettings
from training.difficulty import Difficulty
from training.envelope import Envelope, effective_envelope, protocol_violations
from training.progression import adaptive_violations, limits_from_envelope
from training.protocol import StepKind, expand_protocol, validate_protocol
from training.schemas import ProtocolSpec

__all__ = [
    "add_flush_parser",
    "add_parser",
    "demo_subject",
    "flush_main",
    "flush_outbox",
    "limits_from_assignment",
    "main",
    "run_batch",
    "run_sessions",
]

EXIT_USAGE = 2

#: How far ahead of the wall clock a fast run's simulated timeline may reach.
#: The backend refuses a task that starts more than DUET_UPLOAD_CLOCK_SKEW_S
#: (300 s) after its *now* (backend/services/ingest.py); this keeps a margin
#: for alignment time, which the plan does not know.
SIMULATED_LEAD_LIMIT_S = 240.0


def planned_length_s(spec: ProtocolSpec, countdown_s: float) -> float:
    """Simulated seconds the protocol takes without retries: steps, rests, countdowns."""
    steps = expand_protocol(spec)
    return sum(s.duration_s for s in steps) + countdown_s * sum(
        1 for s in steps if s.kind is not StepKind.REST
    )


def simulated_clock(
    engine: TickEngine, anchor: datetime, anchor_ticks: int
) -> Callable[[], datetime]:
    """Session time as the simulation lives it: the anchor plus engine ticks × dt.

    A fast run covers 70 simulated seconds in a few wall seconds; stamping its
    tasks with the wall clock made Practice 1 (0:00–0:20) overlap Task 1 (0:02)
    in the report. Rests and countdowns are engine time too, so they count.
    """
    return lambda: anchor + timedelta(seconds=(engine.ticks - anchor_ticks) * engine.dt_s)


def limits_from_assignment(assignment: dict[str, Any], rig: Envelope | None = None) -> SafetyLimits:
    """The session's envelope: rig ∩ the backend's position limits (the session's limits
    ∩ the subject's range of motion, intersected by the backend).

    ``rig`` defaults to the hard limits in the settings (``DUET_RIG_POSITION_*_DEG``).
    Raises EnvelopeError when they share no range.
    """
    env = effective_envelope(
        rig if rig is not None else GatewaySettings().rig_envelope,
        session=Envelope.from_deg(assignment["position_limits"]),
    )
    return SafetyLimits().with_envelope(env)


async def run_batch(
    backend_url: str,
    token: str,
    subject_code: str,
    protocol: str,
    *,
    seed: int = 0,
    outbox_dir: Path | None = None,
    fast: bool = True,
    max_upload_rounds: int = 50,
    subject: SubjectConfig | None = None,
    start_difficulty: dict[str, Difficulty] | None = None,
) -> dict[str, Any]:
    """One session. ``subject``: the virtual subject (default: seeded, unimpaired);
    ``start_difficulty`` (phase name → difficulty) overrides the assignment's."""
    client = BackendClient(backend_url, token)
    try:
        assignment = await client.create_session(subject_code, protocol)
        spec = validate_protocol(assignment["protocol"])
        limits = limits_from_assignment(assignment)
        bad = protocol_violations(spec, limits.envelope)
        if bad:
            raise ValueError(
                "the protocol leaves the safety envelope: "
                + "; ".join(f"{k}: {v}" for k, v in bad.items())
            )
        subject_limits = limits_from_envelope(limits.envelope)
        bad = adaptive_violations(spec, subject_limits)
        if bad:
            raise ValueError(
                "adaptive bounds leave the position limits: "
                + "; ".join(f"{k}: {v}" for k, v in bad.items())
            )
        if start_difficulty is None:
            start_difficulty = parse_start_difficulty(assignment.get("start_difficulty"), spec)
        parts = build_sim(seed, subject=subject)
        engine = build_engine(
            parts.rig, mode=LoopMode.FAST if fast else LoopMode.SELF_CLOCKED, limits=limits
        )
        engine.submit(SetLimits(limits))
        directory = outbox_dir or Path(tempfile.mkdtemp(prefix="duet-batch-"))
        outbox = Outbox(directory)
        uploader = Uploader(outbox, client)
        results: list[dict[str, Any]] = []
        countdown_s = 0.5 if fast else 3.0
        # Fast: the session runs in simulated time from now (the session was just
        # created, so every start lies inside its lifetime). A protocol too long
        # for its simulated timeline to stay within the backend's clock skew of
        # the wall clock keeps wall-clock times (compressed, but accepted).
        simulated = fast and planned_length_s(spec, countdown_s) <= SIMULATED_LEAD_LIMIT_S
        # Ticks do not advance before engine.start, so this anchors tick 0 at now.
        clock = simulated_clock(engine, datetime.now(UTC), engine.ticks) if simulated else None

        async def keep(task: FinishedTask) -> None:
            body, problem = await asyncio.to_thread(encode_task, task.metadata, task.channels)
            outbox.put(
                task.metadata["task_id"],
                body,
                rejected_reason=problem,
            )
            results.append(
                {
                    k: task.metadata[k]
                    for k in (
                        "task_id",
                        "kind",
                        "phase_index",
                        "task_index",
                        "attempt",
                        "status",
                        "difficulty",
                        "adjustment",
                    )
                }
                | {"score": task.score}
            )
            await uploader.run_once()

        runner = ProtocolRunner(
            engine,
            on_event=lambda _e: None,
            on_task=keep,
            hooks=parts.hooks,
            countdown_s=countdown_s,
            journal=TaskJournal(directory / "inflight"),
            clock=clock,
        )
        engine.open()
        engine.start(realtime=not fast)
        try:
            # The session's start and end follow the tasks' clock (simulated in a
            # fast run), so the report never ends it before its last task.
            await client.report_status(
                assignment["session_id"], "running", at=clock() if clock else None
            )
            outcome = await runner.run(
                spec,
                assignment["session_id"],
                limits=subject_limits,
                start_difficulty=start_difficulty,
            )
        finally:
            engine.close()
        for _ in range(max_upload_rounds):
            if await uploader.run_once() and outbox.status().count == 0:
                break
            await asyncio.sleep(0.5)
        await client.report_status(
            assignment["session_id"],
            "completed" if outcome == "finished" else "aborted",
            at=clock() if clock else None,
        )
        status = outbox.status()
        scores = [t["score"] for t in results if t["kind"] == "task" and t["score"] is not None]
        virtual = parts.switch.subject if parts.switch is not None else None
        return {
            "session_id": assignment["session_id"],
            "subject_code": subject_code,
            "protocol": spec.name,
            "outcome": outcome,
            "tasks": results,
            "uploaded": uploader.uploaded,
            "outbox_left": status.count,
            "rejected": status.rejected,
            "mean_score": statistics.fmean(scores) if scores else None,
            "start_difficulty": {k: v.model_dump() for k, v in (start_difficulty or {}).items()},
            "reached_difficulty": {k: v.model_dump() for k, v in runner.reached_difficulty.items()},
            "subject_tasks_done": virtual.tasks_done if virtual is not None else None,
        }
    finally:
        await client.close()


def session_line(index: int, count: int, summary: dict[str, Any]) -> str:
    """One human line per session: its mean score and the difficulty it reached."""
    mean = summary["mean_score"]
    text = f"session {index}/{count}: mean score {'—' if mean is None else f'{mean:.1f}'}"
    for phase, d in summary["reached_difficulty"].items():
        text += (
            f"; {phase}: d {d['band_width_deg']:.2f}°, v {d['speed_dps']:.2f}°/s, "
            f"s ×{d['peak_scale']:.3f}"
        )
    return text


def demo_subject(
    seed: int, impairment: float, *, prior_sessions: int = 0, tasks_done: int = 0
) -> SubjectConfig:
    """The virtual subject of a multi-session batch: impaired by ``impairment`` at first.

    Its practised aim is steadier than the default subject's (aim drift 1.2° → 0.6°
    with practice, our choice), so that once the impairment has mostly gone it
    tracks above the adaptation's score target and the difficulty rises, as a
    recovering patient's would; before that it eases. The impairment excess falls
    with ``prior_sessions`` (SubjectConfig.impairment_*).
    """
    return SubjectConfig(
        seed=seed,
        impairment_level=impairment,
        prior_sessions=prior_sessions,
        tasks_done_initial=tasks_done,
        aim_drift_initial_deg=1.2,
        aim_drift_final_deg=0.6,
    )


async def run_sessions(
    backend_url: str,
    token: str,
    subject_code: str,
    protocol: str,
    *,
    sessions: int,
    seed: int = 0,
    impairment: float = 0.0,
    outbox_dir: Path | None = None,
    fast: bool = True,
    echo: bool = True,
) -> dict[str, Any]:
    """``sessions`` sessions of one virtual subject, learning carried over in process.

    Session k (0-based) runs the subject with ``prior_sessions=k`` and the tasks
    it has done so far, seeded ``seed + k`` (each session's noise is new), and
    starts each adaptive phase at the difficulty session k−1 reached.
    """
    if sessions < 1:
        raise ValueError(f"sessions must be at least 1, got {sessions}")
    done: list[dict[str, Any]] = []
    start: dict[str, Difficulty] | None = None
    tasks_done = 0
    for k in range(sessions):
        subject = demo_subject(seed + k, impairment, prior_sessions=k, tasks_done=tasks_done)
        summary = await run_batch(
            backend_url,
            token,
            subject_code,
            protocol,
            seed=seed + k,
            outbox_dir=None if outbox_dir is None else outbox_dir / f"session-{k + 1}",
            fast=fast,
            subject=subject,
            start_difficulty=start,
        )
        done.append(summary)
        tasks_done = summary["subject_tasks_done"] or tasks_done
        reached = summary["reached_difficulty"]
        start = {k2: Difficulty.model_validate(v) for k2, v in reached.items()} or None
        if echo:
            print(session_line(k + 1, sessions, summary), file=sys.stderr, flush=True)
    return {
        "subject_code": subject_code,
        "protocol": protocol,
        "sessions": done,
        "outbox_left": sum(s["outbox_left"] for s in done),
    }


def add_parser(sub: Any) -> None:
    p = sub.add_parser("run-protocol", help="run a protocol with the virtual subject and upload it")
    p.add_argument("--backend", required=True, help="backend base URL, e.g. http://127.0.0.1:8000")
    p.add_argument("--subject", required=True, help="subject code")
    p.add_argument("--protocol", default="quick-demo", help="template name")
    p.add_argument("--fast", action="store_true", help="un-paced (faster than real time)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--sessions",
        type=int,
        default=1,
        help="run this many sessions of one virtual subject, its learning and the "
        "adaptive difficulty carried from one to the next",
    )
    p.add_argument(
        "--impairment",
        type=float,
        default=0.0,
        help="virtual subject's impairment before any session, 0–1 (falls with practice)",
    )
    p.add_argument("--token", help="rig token (default: DUET_RIG_TOKEN)")
    p.add_argument("--outbox", type=Path, help="outbox directory (default: a temporary one)")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    token = args.token or os.environ.get("DUET_RIG_TOKEN")
    if not token:
        print("error: a rig token is required (--token or DUET_RIG_TOKEN)", file=sys.stderr)
        return EXIT_USAGE
    if args.sessions < 1:
        print(f"error: --sessions must be at least 1, got {args.sessions}", file=sys.stderr)
        return EXIT_USAGE
    if not 0.0 <= args.impairment <= 1.0:
        print(f"error: --impairment must lie in [0, 1], got {args.impairment}", file=sys.stderr)
        return EXIT_USAGE
    try:
        if args.sessions == 1 and args.impairment == 0.0:
            summary = asyncio.run(
                run_batch(
                    args.backend,
                    token,
                    args.subject,
                    args.protocol,
                    seed=args.seed,
                    outbox_dir=args.outbox,
                    fast=args.fast,
                )
            )
        else:
            summary = asyncio.run(
                run_sessions(
                    args.backend,
                    token,
                    args.subject,
                    args.protocol,
                    sessions=args.sessions,
                    seed=args.seed,
                    impairment=args.impairment,
                    outbox_dir=args.outbox,
                    fast=args.fast,
                )
            )
    except PermanentUploadError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except ValueError as exc:  # e.g. the session's limits or protocol leave the envelope
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:
        print(f"error: cannot reach the backend at {args.backend}: {exc}", file=sys.stderr)
        return EXIT_USAGE
    print(json.dumps(summary))
    return 0 if summary["outbox_left"] == 0 else 1


async def flush_outbox(
    backend_url: str, token: str, outbox_dir: Path, max_rounds: int = 20
) -> dict[str, Any]:
    """Recover tasks cut short by a crash, then upload everything in the outbox."""
    from gateway.session.recovery import recover_interrupted_tasks

    outbox = Outbox(outbox_dir)
    recovered = recover_interrupted_tasks(TaskJournal(outbox_dir / "inflight"), outbox)
    # A session the crashed gateway was running is reported interrupted, after its tasks.
    reports = SessionReports(outbox_dir / "reports")
    reports.recover()
    client = BackendClient(backend_url, token)
    try:
        uploader = Uploader(outbox, client, reports=reports)
        for _ in range(max_rounds):
            if await uploader.run_once() and outbox.status().count == 0 and not reports.pending():
                break
            await asyncio.sleep(0.5)
    finally:
        await client.close()
    status = outbox.status()
    return {
        "recovered": recovered,
        "uploaded": uploader.uploaded,
        "sessions_reported": uploader.reported,
        "outbox_left": status.count,
        "rejected": status.rejected,
    }


def add_flush_parser(sub: Any) -> None:
    p = sub.add_parser("flush-outbox", help="recover interrupted tasks and upload the outbox")
    p.add_argument("--backend", required=True)
    p.add_argument("--outbox", type=Path, required=True)
    p.add_argument("--token", help="rig token (default: DUET_RIG_TOKEN)")
    p.set_defaults(func=flush_main)


def flush_main(args: argparse.Namespace) -> int:
    token = args.token or os.environ.get("DUET_RIG_TOKEN")
    if not token:
        print("error: a rig token is required (--token or DUET_RIG_TOKEN)", file=sys.stderr)
        return EXIT_USAGE
    summary = asyncio.run(flush_outbox(args.backend, token, args.outbox))
    print(json.dumps(summary))
    return 0 if summary["outbox_left"] == 0 else 1
