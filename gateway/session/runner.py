"""Protocol runner: practice runs, tasks, rests, retries below 60, pause/resume/stop (SPEC §6).

Runs on the asyncio side and drives the TickEngine only through its command
queue. Every wait is measured in engine time (ticks × dt), so a simulated
session in fast mode runs faster than real time and a paced one in real time,
with the same code. A fault aborts the running task — it is kept, marked
aborted with the fault's reason — and pauses the protocol; after a reset the
therapist resumes, and the aborted task is run again as its next attempt.
Pausing during a task does the same with the reason "paused".

Adaptive phases (SPEC §8): a :class:`~training.progression.Progression` says
which difficulty each task runs at and computes each scored task's
adjustment in the worker thread that scores it (``_finish``), between tasks,
never on the tick thread; the adjustment is uploaded with its task and
announced as a ``difficulty`` message.
"""

from __future__ import annotations

import asyncio
import logging
import math
import uuid
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any, Protocol

import numpy as np

from contracts.ws import DifficultyMessage, EventMessage, ProtocolStatus, ReferenceMessage
from gateway.engine import (
    DriveMode,
    LoadReference,
    PreparedReference,
    SetDriveMode,
    StartTask,
    StopTask,
    TickEngine,
)
from gateway.session.journal import TaskJournal
from gateway.session.recorder import (
    RecordedTask,
    TaskRecorder,
    placeholder_channels,
    ring_to_channels,
)
from training.adaptation import AdjustmentRecord, Difficulty, SubjectLimits
from training.metrics import TaskMetrics, compute_task_metrics
from training.progression import DifficultyChange, Progression
from training.protocol import Event, Step, StepKind, expand_protocol, needs_retry, retry_steps
from training.reference import Reference, generate_reference
from training.schemas import PhaseSpec, ProtocolSpec

__all__ = ["FinishedTask", "ProtocolRunner", "RunnerState", "TaskHooks"]

log = logging.getLogger("gateway.runner")


class TaskHooks(Protocol):
    """Who else must know a task starts or ends (the simulator's virtual subject)."""

    def on_prepare(self, step: Step, start_rad: float) -> None:
        """Bring both handles to the task's start angle (the real rig: the therapist does)."""

    def on_task_start(self, step: Step, reference: Reference) -> None: ...

    def on_task_end(self, step: Step) -> None: ...


@dataclass
class FinishedTask:
    """One attempt, ready for the outbox (metadata per docs/upload-protocol.md)."""

    metadata: dict[str, Any]
    channels: dict[str, np.ndarray]
    score: float | None
    #: An adaptive phase's next task, when this task's adjustment set it.
    change: DifficultyChange | None = None


@dataclass
class RunnerState:
    """Mutable progress; :meth:`ProtocolRunner.protocol_status` snapshots it for clients."""

    status: str = "idle"
    protocol: str | None = None
    phase_index: int | None = None
    phase_count: int = 0
    task_index: int | None = None
    task_count: int = 0
    attempt: int = 0
    step: str = "idle"
    last_score: float | None = None
    #: True when a backend session stands behind the run (its tasks are kept
    #: and uploaded); False for a practice run, which keeps nothing.
    recorded: bool = False
    session_id: str | None = None
    difficulty: Difficulty | None = None
    difficulty_reason: str | None = None


@dataclass
class _Control:
    pause: bool = False
    stop: bool = False
    resume: asyncio.Event = field(default_factory=asyncio.Event)


class ProtocolRunner:
    def __init__(
        self,
        engine: TickEngine,
        *,
        on_event: Callable[[EventMessage], None],
        on_task: Callable[[FinishedTask], Awaitable[None]],
        hooks: TaskHooks | None = None,
        countdown_s: float = 3.0,
        poll_s: float = 0.005,
        measured_side: int = 2,
        align_tolerance_deg: float = 2.0,
        align_rest_dps: float = 5.0,
        journal: TaskJournal | None = None,
        journal_every_s: float = 0.5,
        on_reference: Callable[[ReferenceMessage], None] | None = None,
        clock: Callable[[], datetime] | None = None,
        on_difficulty: Callable[[DifficultyMessage], None] | None = None,
    ) -> None:
        self.engine = engine
        # When a task starts (its started_at). The wall clock on a live rig; a fast
        # batch passes simulated time, else its tasks' times would be compressed
        # into the few wall seconds the run takes and overlap in the report.
        self._clock = clock or (lambda: datetime.now(UTC))
        self.recorder = TaskRecorder(engine.ring, engine.dt_s)
        self._on_event = on_event
        self._on_task = on_task
        self.hooks = hooks
        self.countdown_s = countdown_s
        self.poll_s = poll_s
        self.measured_side = measured_side
        self.align_tolerance_rad = math.radians(align_tolerance_deg)
        self.align_rest_rad_s = math.radians(align_rest_dps)
        self.journal = journal
        self.journal_every_s = journal_every_s
        self._on_reference = on_reference
        self._on_difficulty = on_difficulty
        self._progression: Progression | None = None
        self._pause_reason = "paused by therapist"
        self._band: tuple[list[float], list[float]] | None = None
        self.status = RunnerState()
        self.session_id: str | None = None
        self._recorded = True
        self._ctl = _Control()
        self._spec: ProtocolSpec | None = None
        self._step_end_tick: int | None = None

    # ----------------------------------------------------------- controls
    @property
    def running(self) -> bool:
        return self.status.status in ("running", "paused", "faulted")

    def pause(self, reason: str = "paused by therapist") -> None:
        if self.status.status == "running":
            self._pause_reason = reason
            self._ctl.pause = True
            self._ctl.resume.clear()

    def resume(self) -> None:
        self._ctl.pause = False
        self._ctl.resume.set()

    def stop(self) -> None:
        self._ctl.stop = True
        self._ctl.resume.set()

    def protocol_status(self) -> ProtocolStatus:
        countdown = None
        if self._step_end_tick is not None:
            countdown = max(0.0, (self._step_end_tick - self.engine.ticks) * self.engine.dt_s)
        fields = vars(self.status).copy()
        if fields["last_score"] is not None:
            fields["last_score"] = min(100.0, max(0.0, fields["last_score"]))
        return ProtocolStatus(**fields, countdown_s=countdown)

    # ---------------------------------------------------------------- run
    @property
    def reached_difficulty(self) -> dict[str, Difficulty]:
        """Adaptive phase name → the difficulty the last run reached (next session's start)."""
        return self._progression.reached() if self._progression is not None else {}

    async def run(
        self,
        spec: ProtocolSpec,
        session_id: str | None = None,
        *,
        recorded: bool = True,
        limits: SubjectLimits | None = None,
        start_difficulty: dict[str, Difficulty] | None = None,
    ) -> str:
        """Run the whole protocol; returns "finished" or "stopped".

        ``recorded=False`` is a practice run: scores are shown, but no task is
        journaled or handed to ``on_task`` (nothing to upload it to).
        ``limits`` holds adapted peaks inside the session's position limits;
        ``start_difficulty`` (phase name → difficulty) starts adaptive phases
        where the last session got to (clipped into each phase's bounds).
        """
        self._spec = spec
        self._progression = Progression(spec, limits, start_difficulty)
        self.session_id = session_id or str(uuid.uuid4())
        self._recorded = recorded
        self._ctl = _Control()
        plan = expand_protocol(spec)
        task_counts = [len(p.tasks) for p in spec.phases]
        self.status = RunnerState(
            status="running",
            protocol=spec.name,
            phase_count=len(spec.phases),
            recorded=recorded,
            session_id=session_id if recorded else None,
        )
        self._emit("protocol_start", message=spec.name)
        outcome = "finished"
        try:
            queue = list(plan)
            last_phase = -1
            while queue:
                step = queue.pop(0)
                if step.phase_index != last_phase:
                    if last_phase >= 0:
                        self._emit("phase_end", phase_index=last_phase)
                    last_phase = step.phase_index
                    self._emit("phase_start", phase_index=step.phase_index)
                self.status.phase_index = step.phase_index
                self.status.task_count = task_counts[step.phase_index]
                if step.kind is StepKind.REST:
                    await self._rest(step)
                    continue
                result = await self._task(step)
                phase = spec.phases[step.phase_index]
                if result == "aborted":
                    # Fault or pause: kept and marked; run it again after resume.
                    await self._hold_until_resumed()
                    queue.insert(0, step.model_copy(update={"attempt": step.attempt + 1}))
                    continue
                if (
                    step.kind is StepKind.TASK
                    and isinstance(result, float)
                    and needs_retry(result, phase, step.attempt)
                ):
                    self._emit(
                        "retry",
                        phase_index=step.phase_index,
                        task_index=step.task_index,
                        attempt=step.attempt,
                        score=result,
                        message="Let's repeat this one",
                    )
                    queue[:0] = retry_steps(step, phase.rest_s)
            if last_phase >= 0:
                self._emit("phase_end", phase_index=last_phase)
        except _Stopped:
            outcome = "stopped"
        finally:
            self.engine.submit(SetDriveMode(DriveMode.FREE))
            self._step_end_tick = None
        self.status = RunnerState(
            status="finished" if outcome == "finished" else "stopped",
            protocol=spec.name,
            phase_count=len(spec.phases),
            step="done",
            last_score=self.status.last_score,
            recorded=recorded,
            session_id=self.status.session_id,
        )
        self._emit("protocol_end" if outcome == "finished" else "stopped", message=outcome)
        return outcome

    # ------------------------------------------------------------- steps
    async def _rest(self, step: Step) -> None:
        self.status.step = "phase_rest" if step.rest_reason == "between-phases" else "rest"
        self._emit("rest_start", phase_index=step.phase_index, duration_s=step.duration_s)
        await self._wait_engine_s(step.duration_s, allow_pause=True)
        self._emit("rest_end", phase_index=step.phase_index)

    async def _task(self, step: Step) -> float | str | None:
        assert step.task is not None and self._progression is not None
        # An adaptive phase's task runs at the progression's difficulty (a retry at
        # the failed attempt's: nothing was adjusted since). Microseconds: inline.
        task, difficulty = self._progression.task_for(step)
        step = step.model_copy(update={"task": task})
        self.status.difficulty = difficulty
        reference = await asyncio.to_thread(generate_reference, task)
        prepared = await asyncio.to_thread(
            PreparedReference.from_reference, reference, f"p{step.phase_index}-t{step.task_index}"
        )
        self.status.task_index = step.task_index
        self.status.attempt = step.attempt
        await self._wait_no_fault()
        await self._align(step, float(reference.theta_ref_rad[0]))
        self.status.step = "countdown"
        await self._wait_engine_s(self.countdown_s, allow_pause=True)
        await self._wait_no_fault()

        self.engine.submit(LoadReference(prepared))
        self.engine.submit(SetDriveMode(DriveMode.ASSISTED))
        if self.hooks is not None:
            self.hooks.on_task_start(step, reference)
        start_tick = self.engine.ticks
        self.recorder.begin(start_tick)
        self.engine.submit(StartTask())
        started_at = self._clock()
        metadata = self._metadata(step, started_at, difficulty)
        journal = self.journal if self._recorded else None
        if journal is not None:
            await asyncio.to_thread(journal.begin, metadata["task_id"], metadata)
        self.status.step = "practice" if step.kind is StepKind.PRACTICE else "task"
        if Event.BEEP in step.start_events:
            self._emit("beep", message="start")
        self._emit(
            "task_start",
            phase_index=step.phase_index,
            task_index=step.task_index,
            attempt=step.attempt,
            duration_s=step.duration_s,
        )
        # The band at 100 Hz in degrees, announced once the first task row exists.
        self._band = (
            [math.degrees(x) for x in prepared.upper[::_BAND_DECIMATION]],
            [math.degrees(x) for x in prepared.lower[::_BAND_DECIMATION]],
        )
        abort_reason = await self._wait_task(len(prepared), metadata["task_id"])
        recorded = self.recorder.finish()
        self.engine.submit(SetDriveMode(DriveMode.FREE))
        if self.hooks is not None:
            self.hooks.on_task_end(step)
        if Event.BEEP in step.end_events:
            self._emit("beep", message="end")

        finished = await asyncio.to_thread(self._finish, step, recorded, metadata, abort_reason)
        if self._recorded:
            await self._on_task(finished)
        if journal is not None:
            # Only now is the attempt safely in the outbox.
            await asyncio.to_thread(journal.discard, metadata["task_id"])
        self._emit(
            "task_end",
            phase_index=step.phase_index,
            task_index=step.task_index,
            attempt=step.attempt,
            message=abort_reason,
        )
        if abort_reason == _STOPPED_REASON:
            raise _Stopped  # the attempt is kept (outbox) and marked; the protocol ends
        if abort_reason is not None:
            return "aborted"
        if finished.score is not None:
            self.status.last_score = finished.score
            phase = self._phase(step)
            self._emit(
                "score",
                phase_index=step.phase_index,
                task_index=step.task_index,
                attempt=step.attempt,
                score=finished.score,
                passed=finished.score >= phase.retry_below_score,
            )
        if finished.change is not None:
            self._announce(finished.change)
        return finished.score

    def _announce(self, change: DifficultyChange) -> None:
        """The next task's difficulty: into the state (a new tab sees it) and to every tab."""
        self.status.difficulty = change.difficulty
        self.status.difficulty_reason = change.reason
        if self._on_difficulty is None:
            return
        self._on_difficulty(
            DifficultyMessage(
                t=self.engine.ticks * self.engine.dt_s,
                phase_index=change.phase_index,
                task_index=change.task_index,
                difficulty=change.difficulty,
                previous=change.previous,
                direction=change.direction,
                reason=change.reason[:1000],
                patient_message=change.patient_message,
                delta_k=change.adjustment.delta_k,
            )
        )

    def _metadata(
        self, step: Step, started_at: datetime, difficulty: Difficulty | None = None
    ) -> dict[str, Any]:
        """Upload metadata (docs/upload-protocol.md); status is settled when the task ends."""
        assert step.task is not None
        phase = self._phase(step)
        return {
            "task_id": str(uuid.uuid4()),
            "session_id": self.session_id,
            "phase_index": step.phase_index,
            "task_index": step.task_index or 0,
            "attempt": step.attempt,
            "kind": "practice" if step.kind is StepKind.PRACTICE else "task",
            "status": "aborted",
            "fault_reason": "gateway stopped during the task",
            "started_at": started_at.isoformat(),
            "mode": str(step.mode),
            "direction": str(step.direction),
            "pattern": str(step.pattern),
            "measured_side": self.measured_side,
            "parameters": step.task.model_dump(mode="json"),
            "retry_below_score": phase.retry_below_score,
            "supply_v": self.engine.supply_voltage_v,
            "emf_constant_v_s": self._emf_constant(),
            "live_score": None,
            "events": [{"t_s": 0.0, "kind": "task_start", "detail": {}}],
            # Adaptive phases: what this task ran at (its adjustment is added when scored).
            "difficulty": difficulty.model_dump(mode="json") if difficulty is not None else None,
            "adjustment": None,
        }

    def _emf_constant(self) -> float:
        """kE·N of the measured (slave) side, for η_E ([LI] Eq. 12); SPEC defaults otherwise."""
        ke = self.engine.rig.torque_constant_nm_per_a
        ratio = float(self.engine.rig.gear_ratios[self.measured_side - 1])
        return ke * ratio

    def _finish(
        self,
        step: Step,
        recorded: RecordedTask,
        metadata: dict[str, Any],
        abort_reason: str | None,
    ) -> FinishedTask:
        assert step.task is not None
        channels = ring_to_channels(recorded, self.engine.dt_s) or placeholder_channels()
        score: float | None = None
        change: DifficultyChange | None = None
        adjustment: dict[str, Any] | None = None
        if recorded.n_samples >= 2 and abort_reason is None:
            try:
                metrics = compute_task_metrics(
                    channels["t_s"],
                    channels["theta_ref_rad"],
                    channels["omega_ref_rad_s"],
                    channels["theta_1_rad"],
                    channels["theta_2_rad"],
                    channels["omega_1_rad_s"],
                    channels["omega_2_rad_s"],
                    math.radians(step.task.band_width_deg),
                    measured_side=self.measured_side,
                )
                score = metrics.score
            except ValueError as exc:
                log.warning("task could not be scored: %s", exc)
            else:
                record, change = self._adjust(step, metrics)
                if record is not None:
                    adjustment = record.model_dump(mode="json")
        metadata = {
            **metadata,
            "status": "completed" if abort_reason is None else "aborted",
            "fault_reason": abort_reason,
            "live_score": score,
            "adjustment": adjustment,
        }
        if abort_reason is not None:
            end_t = float(channels["t_s"][-1]) if recorded.n_samples else 0.0
            metadata["events"] = [
                *metadata["events"],
                {
                    "t_s": end_t,
                    "kind": "task_abort",
                    "detail": {"reason": abort_reason, "dropped_rows": recorded.dropped_rows},
                },
            ]
        return FinishedTask(metadata=metadata, channels=channels, score=score, change=change)

    def _adjust(
        self, step: Step, metrics: TaskMetrics
    ) -> tuple[AdjustmentRecord | None, DifficultyChange | None]:
        """This scored attempt's adjustment (worker thread: the tick thread never waits)."""
        assert self._progression is not None
        if not self._progression.adaptive(step.phase_index):
            return None, None
        phase = self._phase(step)
        will_retry = step.kind is StepKind.TASK and needs_retry(metrics.score, phase, step.attempt)
        try:
            return self._progression.after_task(step, metrics, will_retry=will_retry)
        except ValueError as exc:
            # Bounds were checked before the run; if the law still refuses (a metric
            # out of its domain), the difficulty holds rather than the session ending.
            log.error("adjustment failed, difficulty unchanged: %s", exc)
            return None, None

    def _phase(self, step: Step) -> PhaseSpec:
        assert self._spec is not None
        return self._spec.phases[step.phase_index]

    # -------------------------------------------------------------- waits
    async def _align(self, step: Step, start_rad: float) -> None:
        """Engage only with both handles together at the start angle and at rest.

        Closing the loop on a gap would snap the handles together (the position
        term of Eq. 15 acting on the whole gap at once) and trip the
        acceleration limit; so the runner waits, asking for alignment, until
        |θ1 − θ2| and each handle's distance to θ_ref(0) are within tolerance.
        """
        if self.hooks is not None:
            self.hooks.on_prepare(step, start_rad)
        asked = False
        self.status.step = "countdown"
        while True:
            latest = self.engine.ring.latest()
            if latest is not None:
                th1, th2 = latest.theta_1_rad, latest.theta_2_rad
                aligned = (
                    abs(th1 - th2) <= self.align_tolerance_rad
                    and abs(th1 - start_rad) <= 2 * self.align_tolerance_rad
                    and abs(th2 - start_rad) <= 2 * self.align_tolerance_rad
                    and abs(latest.omega_1_rad_s) <= self.align_rest_rad_s
                    and abs(latest.omega_2_rad_s) <= self.align_rest_rad_s
                )
                if aligned:
                    return
            if not asked:
                asked = True
                self._emit(
                    "align",
                    phase_index=step.phase_index,
                    task_index=step.task_index,
                    message=f"bring both handles to {math.degrees(start_rad):.0f}°",
                )
            if self._ctl.stop:
                raise _Stopped
            if self._ctl.pause or self.engine.fault is not None:
                self.status.status = "paused" if self._ctl.pause else "faulted"
                await self._hold_until_resumed()
            await asyncio.sleep(self.poll_s * 4)

    async def _wait_task(self, n_samples: int, task_id: str) -> str | None:
        """Until the reference has run out; returns why it was cut short, if it was."""
        engine = self.engine
        self._step_end_tick = engine.ticks + n_samples
        begun = False
        loop = asyncio.get_running_loop()
        next_journal = loop.time() + self.journal_every_s
        while True:
            self.recorder.poll()
            if self._band is not None and self._on_reference is not None:
                first = self.recorder.first_row()
                if first is not None:
                    upper, lower = self._band
                    self._band = None
                    self._on_reference(
                        ReferenceMessage(
                            t0=first["t_s"],
                            dt=engine.dt_s * _BAND_DECIMATION,
                            theta_upper=upper,
                            theta_lower=lower,
                        )
                    )
            if self.journal is not None and self._recorded and loop.time() >= next_journal:
                next_journal = loop.time() + self.journal_every_s
                await asyncio.to_thread(self.journal.append, task_id, self.recorder.take_new())
            if self._ctl.stop:
                engine.submit(StopTask())
                await self._settle()
                return _STOPPED_REASON
            fault = engine.fault
            if fault is not None:
                engine.submit(StopTask())
                await self._settle()
                self.status.status = "faulted"
                return f"fault: {fault.reason}"
            if self._ctl.pause:
                engine.submit(StopTask())
                await self._settle()
                self.status.status = "paused"
                self._emit("paused", message="paused during a task")
                return self._pause_reason
            if engine.task_running:
                begun = True
            elif begun:
                self._step_end_tick = None
                return None
            await asyncio.sleep(self.poll_s)

    async def _settle(self) -> None:
        # Give the RT thread a couple of ticks to act on StopTask.
        target = self.engine.ticks + 2
        for _ in range(200):
            if self.engine.ticks >= target or not self.engine.running:
                break
            await asyncio.sleep(self.poll_s)

    async def _wait_engine_s(self, seconds: float, *, allow_pause: bool) -> None:
        engine = self.engine
        remaining_ticks = round(seconds / engine.dt_s)
        last = engine.ticks
        while remaining_ticks > 0:
            self._step_end_tick = engine.ticks + remaining_ticks
            if self._ctl.stop:
                raise _Stopped
            if allow_pause and self._ctl.pause:
                self.status.status = "paused"
                self._emit("paused")
                await self._hold_until_resumed()
                last = engine.ticks
                continue
            if engine.fault is not None:
                # A fault during a rest or countdown holds the protocol as one during a
                # task does: after the reset only the therapist's resume carries on. (A
                # fault reset before the rest ended used to let the next task start.)
                self.status.status = "faulted"
                await self._hold_until_resumed()
                last = engine.ticks
                continue
            await asyncio.sleep(self.poll_s)
            now = engine.ticks
            remaining_ticks -= now - last
            last = now
        self._step_end_tick = None

    async def _wait_no_fault(self) -> None:
        if self.engine.fault is not None:
            self.status.status = "faulted"
            await self._hold_until_resumed()

    async def _hold_until_resumed(self) -> None:
        """Paused or faulted: wait for resume (a fault must also be reset first)."""
        while True:
            if self._ctl.stop:
                raise _Stopped
            if not self._ctl.pause and self._ctl.resume.is_set() and self.engine.fault is None:
                break
            self._ctl.resume.clear() if self.engine.fault is not None else None
            await asyncio.sleep(self.poll_s * 4)
        self._ctl.resume.clear()
        self.status.status = "running"
        self._emit("resumed")

    def _emit(self, kind: str, **fields: Any) -> None:
        message = EventMessage(event=kind, t=self.engine.ticks * self.engine.dt_s, **fields)  # type: ignore[arg-type]
        self._on_event(message)


_STOPPED_REASON = "stopped by therapist"
#: Ticks per point of the band sent for the look-ahead (1 kHz → 100 Hz).
_BAND_DECIMATION = 10


class _Stopped(Exception):
    pass
