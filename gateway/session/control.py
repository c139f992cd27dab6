"""Session control: which protocol a ``start_protocol`` runs, in which envelope, recorded where.

A start names a backend session assigned to this rig, a subject (the session is
created first), a template, or a spec. Every protocol is checked against the
envelope it will run in before it starts; a session's limits (rig ∩ the
backend's) are applied for the run and the rig's defaults restored after it:
the envelope only narrows (DESIGN §1). The run's start and end are reported to
the backend (its end after the session's last task is uploaded).

Adaptive phases (SPEC §8) are checked too: bounds that would put a peak (at the
largest peak scale, with half the widest band) outside the session's position
limits are refused before any motion, naming the field. A session's
``start_difficulty`` (the backend's: where the last session got to) starts
each adaptive phase; absent or empty, the phases start from their tasks as written.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from typing import Any, Protocol

import httpx
from pydantic import BaseModel, ValidationError

from contracts.ws import EventMessage, ProtocolError, StartProtocolCommand
from gateway.control.safety import SafetyLimits
from gateway.engine import SetLimits, TickEngine
from gateway.session.backend_client import BackendClient, PermanentUploadError
from gateway.session.reports import SessionReports
from gateway.session.runner import ProtocolRunner
from gateway.session.sync import Assignment, BackendSync
from gateway.session.uploader import Uploader
from training.difficulty import Difficulty
from training.envelope import Envelope, effective_envelope, intersect
from training.envelope import protocol_violations as envelope_violations
from training.progression import adaptive_violations, limits_from_envelope
from training.protocol import get_template, validate_protocol
from training.schemas import ProtocolSpec

__all__ = ["Outlet", "SessionControl", "parse_start_difficulty", "validation_text"]

log = logging.getLogger("gateway.app")


class Outlet(Protocol):
    """Where session control tells the browsers (the websocket server)."""

    def broadcast(self, message: BaseModel) -> None: ...

    def push_state(self) -> None: ...


def validation_text(exc: ValidationError) -> str:
    """The first error of ``exc`` in one line: ``where: what``."""
    err = exc.errors(include_url=False)[0]
    loc = ".".join(str(p) for p in err["loc"])
    return f"{loc}: {err['msg']}" if loc else str(err["msg"])


def parse_start_difficulty(raw: Any, spec: ProtocolSpec) -> dict[str, Difficulty]:
    """The assignment's ``start_difficulty``: phase name → Difficulty (deg, °/s, scale).

    None or {} → {} (every adaptive phase starts from its tasks as written).
    Names of phases this protocol does not have (or that are not adaptive) are
    ignored: the protocol may have changed since the difficulty was reached.
    Raises ValueError naming the field (``start_difficulty.<phase>.<field>``).
    """
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise ValueError("start_difficulty: expected an object of phase name → difficulty")
    adaptive = {p.name for p in spec.phases if p.adaptive is not None}
    out: dict[str, Difficulty] = {}
    for name, value in raw.items():
        if name not in adaptive:
            log.info("start_difficulty for %r ignored: no adaptive phase of that name", name)
            continue
        try:
            out[name] = Difficulty.model_validate(value)
        except ValidationError as exc:
            raise ValueError(f"start_difficulty.{name}.{validation_text(exc)}") from None
    return out


class SessionControl:
    """Starts protocol runs (checked against their envelope), runs them, reports them."""

    def __init__(
        self,
        engine: TickEngine,
        runner: ProtocolRunner,
        outlet: Outlet,
        *,
        default_limits: SafetyLimits,
        backend: BackendClient | None,
        sync: BackendSync | None,
        reports: SessionReports,
        uploader: Uploader | None,
    ) -> None:
        self.engine = engine
        self.runner = runner
        self.outlet = outlet
        #: The rig's limits outside a session; their envelope bounds every session's.
        self.default_limits = default_limits
        self.hard_envelope = default_limits.envelope
        self.backend = backend
        self.sync = sync
        self.reports = reports
        self.uploader = uploader
        #: The backend session being run (None: none, or a practice run).
        self.session: Assignment | None = None
        self.run_task: asyncio.Task[None] | None = None

    @property
    def session_id(self) -> str | None:
        return self.session.session_id if self.session is not None else None

    @property
    def busy(self) -> bool:
        return self.runner.running or (self.run_task is not None and not self.run_task.done())

    async def start(self, msg: StartProtocolCommand) -> None:
        """Check ``start_protocol`` and start the run (ProtocolError: refused, nothing runs)."""
        cmd = "start_protocol"
        if self.busy:
            raise ProtocolError("a protocol is already running: stop it first", None, cmd)
        if self.engine.fault is not None:
            raise ProtocolError("a fault is latched: reset it first", None, cmd)
        assignment: Assignment | None = None
        limits: SafetyLimits | None = None
        start: dict[str, Difficulty] = {}
        if msg.session_id is not None:
            assigned = self.sync.assignment if self.sync is not None else None
            if assigned is None or assigned.session_id != msg.session_id:
                raise ProtocolError(
                    "no session with this id is assigned to this rig", "session_id", cmd
                )
            assignment = assigned
            # The backend's session is the source of truth for what to run.
            try:
                spec = validate_protocol(assigned.protocol)
                limits = self.session_limits(assigned)
                start = parse_start_difficulty(assigned.start_difficulty, spec)
            except (ValidationError, ValueError, TypeError, KeyError) as exc:
                text = validation_text(exc) if isinstance(exc, ValidationError) else str(exc)
                raise ProtocolError(
                    f"assigned session is invalid: {text}", "session_id", cmd
                ) from None
            self.check_fits(spec, limits, "session_id", cmd)
        elif msg.protocol is not None:
            try:
                spec = get_template(msg.protocol)
            except ValueError as exc:
                raise ProtocolError(str(exc), "protocol", cmd) from None
            self.check_fits(spec, self.default_limits, "protocol", cmd)
        else:
            try:
                spec = validate_protocol(msg.spec)
            except ValidationError as exc:
                raise ProtocolError(validation_text(exc), "spec", cmd) from None
            self.check_fits(spec, self.default_limits, "spec", cmd)
        if assignment is None and msg.subject_id is not None:
            # A run with a subject is always recorded: its session is made first.
            assignment = await self._session_for_subject(msg.subject_id, msg, spec, cmd)
            limits = self.session_limits(assignment)
            try:
                start = parse_start_difficulty(assignment.start_difficulty, spec)
            except ValueError as exc:
                text = f"the new session is invalid: {exc}"
                raise ProtocolError(text, "subject_id", cmd) from None
            self.check_fits(spec, limits, "subject_id", cmd)
        self.run_task = asyncio.create_task(self._run(spec, assignment, limits, start))

    async def stop(self, timeout_s: float = 5.0) -> None:
        """Stop the run (kept and reported as its runner ends it); cancel it after ``timeout_s``."""
        self.runner.stop()
        if self.run_task is not None:
            with contextlib.suppress(TimeoutError, asyncio.CancelledError):
                await asyncio.wait_for(asyncio.shield(self.run_task), timeout=timeout_s)
            if not self.run_task.done():
                self.run_task.cancel()

    async def _session_for_subject(
        self, subject_id: str, msg: StartProtocolCommand, spec: ProtocolSpec, cmd: str
    ) -> Assignment:
        """Create the backend session for a start that names a subject (issue 12 item 4).

        Refused when there is no backend to record it in: the run would save
        nothing while the therapist believes it is the subject's session.
        """
        if self.backend is None:
            raise ProtocolError(
                "a run with a subject is recorded, and this gateway has no backend "
                "(set DUET_BACKEND_URL and DUET_RIG_TOKEN), or start a practice run "
                "without a subject",
                "subject_id",
                cmd,
            )
        if not subject_id.isdigit() or not 0 < int(subject_id) <= 2**53:
            raise ProtocolError("expected the backend's subject id (digits)", "subject_id", cmd)
        try:
            raw = await self.backend.create_session(
                None,
                msg.protocol,
                spec.model_dump(mode="json") if msg.protocol is None else None,
                subject_id=int(subject_id),
            )
        except PermanentUploadError as exc:
            raise ProtocolError(
                f"the backend refused the session: {exc}"[:500], "subject_id", cmd
            ) from None
        except httpx.HTTPError as exc:
            raise ProtocolError(
                f"cannot reach the backend to record the session: {exc}"[:500], "subject_id", cmd
            ) from None
        return Assignment.from_backend(raw)

    def session_limits(self, assignment: Assignment) -> SafetyLimits:
        """The session's envelope: rig ∩ the backend's (session limits ∩ subject's range of
        motion, which the backend intersects: the rig never sees the subject's record).

        Raises EnvelopeError (a layer is malformed or the layers share no range).
        """
        env = effective_envelope(
            self.hard_envelope, session=Envelope.from_deg(assignment.position_limits_deg)
        )
        return self.default_limits.with_envelope(env)

    @staticmethod
    def check_fits(spec: ProtocolSpec, limits: SafetyLimits, field: str, cmd: str) -> None:
        """Refuse, before it starts, a protocol whose angles leave the envelope, or
        an adaptive phase whose bounds would put peaks outside it."""
        bad = envelope_violations(spec, limits.envelope)
        if bad:
            where, what = next(iter(bad.items()))
            more = f" (and {len(bad) - 1} more task(s))" if len(bad) > 1 else ""
            raise ProtocolError(
                f"protocol {spec.name!r} leaves the safety envelope: {where}: {what}{more}",
                field,
                cmd,
            )
        if not any(p.adaptive is not None for p in spec.phases):
            return
        try:
            adaptive_bad = adaptive_violations(spec, limits_from_envelope(limits.envelope))
        except ValueError as exc:  # no room for any task inside these limits
            adaptive_bad = {"position limits": str(exc)}
        if adaptive_bad:
            where, what = next(iter(adaptive_bad.items()))
            raise ProtocolError(
                f"protocol {spec.name!r}: adaptive bounds leave the position limits: "
                f"{where}: {what}"[:500],
                field,
                cmd,
            )

    def apply_limits(self, limits: SafetyLimits) -> None:
        # Clamp whatever arrives to the rig's hard limits: nothing widens them,
        # whatever path built ``limits`` (an empty intersection is refused).
        limits = limits.with_envelope(
            intersect([("rig limits", self.hard_envelope), ("requested", limits.envelope)])
        )
        # The host supervisor first; a serial rig's firmware backstop too (the
        # driver widens them by its margins so the host trips first, but never
        # beyond the firmware's own hard limits).
        self.engine.submit(SetLimits(limits))
        try:
            self.engine.rig.send_limits(limits)
        except ValueError as exc:
            log.error("firmware refused the session limits: %s", exc)

    async def _report(self, session_id: str, status: str, reason: str | None = None) -> None:
        if self.backend is None:
            return
        try:
            await self.backend.report_status(session_id, status, reason)
        except Exception as exc:  # the session goes on; the backend learns later
            log.warning("could not report session %s %s: %s", session_id, status, exc)

    async def _run(
        self,
        spec: ProtocolSpec,
        assignment: Assignment | None,
        limits: SafetyLimits | None,
        start: dict[str, Difficulty] | None = None,
    ) -> None:
        session_id = assignment.session_id if assignment else None
        self.session = assignment
        self.outlet.push_state()  # the websocket process authorizes limb_input by it
        if limits is not None:
            self.apply_limits(limits)
        if session_id is not None:
            # Until its end is queued: a crash from here on is reported at restart.
            await asyncio.to_thread(self.reports.begin, session_id)
            await self._report(session_id, "running")
        else:
            log.info("practice run of %s: not recorded (no subject, no session)", spec.name)
        outcome = "error"
        try:
            envelope = (limits if limits is not None else self.default_limits).envelope
            outcome = await self.runner.run(
                spec,
                session_id,
                recorded=session_id is not None,
                limits=limits_from_envelope(envelope),
                start_difficulty=start,
            )
        except asyncio.CancelledError:
            outcome = "stopped"
            raise
        except Exception as exc:
            log.exception("protocol %s failed", spec.name)
            self.outlet.broadcast(
                EventMessage(
                    event="stopped",
                    t=self.engine.ticks * self.engine.dt_s,
                    message=f"error: {exc}"[:500],
                )
            )
        finally:
            if limits is not None:
                self.apply_limits(self.default_limits)
            if session_id is not None:
                status = "completed" if outcome == "finished" else "aborted"
                reason = None if outcome == "finished" else outcome
                # Sent by the uploader once the session's last tasks are uploaded.
                self.reports.end(session_id, status, reason)
                if self.uploader is not None:
                    self.uploader.notify()
            self.session = None
            self.outlet.push_state()
