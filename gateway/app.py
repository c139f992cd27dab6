"""GatewayApp: one rig's gateway process, composed (DESIGN §1).

::

    rig (SimRig + VirtualSubject | InteractiveLimb, or SerialRig)
      └─ TickEngine (RT thread)  ──ring (shared memory)──►  websocket process
                 ▲ submit()/estop()             │ commands    (StreamServer, ws://HOST:PORT/ws)
                 └──────── ProtocolRunner ◄─────┘
                               │ on_task: Parquet → Outbox → Uploader ──► backend
                               BackendSync (heartbeats, session assignment)

Everything here runs on the asyncio thread except the tick loop, which only
ever sees :meth:`TickEngine.submit` / :meth:`TickEngine.estop` (lock-free).
Slow work (Parquet encoding, fsyncs in the outbox, directory scans for the
outbox status) goes to worker threads with :func:`asyncio.to_thread`, so the
event loop keeps its 20 ms batch cadence.

The parts, each in its own module: the rig and engine come from
:mod:`gateway.compose` (the builder every start path uses); commands go through
the command table (:mod:`gateway.commands`, with their permissions);
``start_protocol`` and a run's envelope through :mod:`gateway.session.control`;
engine events become messages in :mod:`gateway.translate`. The simulated limbs
(:mod:`gateway.rig.sim.switch`) are driven by the virtual subject until the
browser takes them over (``limb_input``, ``set_driver``); ``interactive=True``
starts with the browser.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import logging
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import httpx
from pydantic import BaseModel

from contracts.ws import (
    AuthMode,
    ClientMessage,
    Direction,
    EventMessage,
    FaultMessage,
    HelloMessage,
    LoopHealth,
    Mode,
    OutboxStatus,
    Pattern,
    StateMessage,
)
from gateway.commands import dispatch
from gateway.compose import ConfigError, RigParts, build_engine, build_lsl, build_rig
from gateway.control.safety import SafetyLimits
from gateway.engine import EngineEvent
from gateway.loop.scheduler import LoopMode
from gateway.rig.base import Rig
from gateway.session.backend_client import BackendClient
from gateway.session.control import SessionControl
from gateway.session.journal import TaskJournal
from gateway.session.outbox import Outbox, RejectedSummary
from gateway.session.recording import encode_task
from gateway.session.recovery import recover_interrupted_tasks
from gateway.session.reports import SessionReports
from gateway.session.rom import RomCheckControl
from gateway.session.runner import FinishedTask, ProtocolRunner, TaskHooks
from gateway.session.sync import BackendSync
from gateway.session.uploader import Uploader
from gateway.settings import GatewaySettings
from gateway.stream.limbslot import LimbSlot
from gateway.stream.process import StreamProcess
from gateway.stream.server import (
    AuthPolicy,
    ClientInfo,
    ServerConfig,
    StreamServer,
    check_bind_host,
)
from gateway.translate import EventTranslator, comms_counters, rig_lifecycle
from training.envelope import EnvelopeError, intersect
from training.protocol import Step
from training.reference import Reference

if TYPE_CHECKING:  # the simulator is loaded only for a simulated rig
    from gateway.rig.sim.switch import DriverSwitch

__all__ = ["AppOptions", "ConfigError", "GatewayApp", "gateway_version"]

log = logging.getLogger("gateway.app")


def gateway_version() -> str:
    try:
        return metadata.version("duet")
    except metadata.PackageNotFoundError:  # pragma: no cover - not installed
        return "0.1.0"


@dataclass(frozen=True)
class AppOptions:
    """How to build one gateway (the CLI fills this from its arguments)."""

    rig: str = "sim"  # "sim" | "serial:PATH"
    host: str = "127.0.0.1"
    port: int = 8765  # 0: any free port (tests)
    interactive: bool = False
    seed: int = 0
    #: None: self-clocked for the simulator, device-clocked for a serial rig.
    loop_mode: LoopMode | None = None
    realtime: bool = True
    cpu: int | None = None
    #: Runner countdown before each task (s); tests shorten it.
    countdown_s: float = 3.0
    #: Default position limits when no session says otherwise.
    limits: SafetyLimits | None = None
    server: ServerConfig = field(default_factory=ServerConfig)
    #: Run the websocket server in its own process (gateway.stream.process),
    #: so streaming to browsers never holds the tick thread's GIL. False: in
    #: this process (tests that reach into the server's internals).
    stream_process: bool = True
    #: With ``stream_process``: the websocket process validates ``limb_input`` and
    #: writes it to shared memory the tick reads (gateway.stream.limbslot), so
    #: driving the limb costs this process nothing. False: every input comes
    #: here over the IPC socket (the old path; bench/bench_ws_limits.py compares).
    limb_slot: bool = True
    #: How often engine events (faults, resets) are turned into messages.
    pump_period_s: float = 0.005
    housekeeping_period_s: float = 1.0
    heartbeat_interval_s: float = 5.0
    #: The clock websocket tickets' expiry is judged by (unix s). Tests inject one;
    #: honoured with ``stream_process=False`` (the websocket process uses time.time).
    ticket_clock: Callable[[], float] = time.time
    #: Lab Streaming Layer outlets (gateway.lsl); None: as ``DUET_LSL`` says.
    lsl: bool | None = None


class _ModeHooks:
    """Runner hooks: remember the step's mode for ``state`` and pass it on."""

    def __init__(self, app: GatewayApp, inner: TaskHooks | None) -> None:
        self.app = app
        self.inner = inner

    def on_prepare(self, step: Step, start_rad: float) -> None:
        if self.inner is not None:
            self.inner.on_prepare(step, start_rad)

    def on_task_start(self, step: Step, reference: Reference) -> None:
        self.app.mode = str(step.mode)  # type: ignore[assignment]
        self.app.direction = str(step.direction)  # type: ignore[assignment]
        self.app.pattern = str(step.pattern)  # type: ignore[assignment]
        if self.inner is not None:
            self.inner.on_task_start(step, reference)
        self.app.server_push_state()

    def on_task_end(self, step: Step) -> None:
        if self.inner is not None:
            self.inner.on_task_end(step)


class GatewayApp:
    """Builds and runs one gateway; ``await start()`` … ``await stop()``.

    ``rig`` may be passed in (tests, a rig built elsewhere); otherwise it is
    built from ``options.rig``. ``backend`` overrides the BackendClient built
    from the settings (tests use an httpx mock transport through it).
    """

    def __init__(
        self,
        settings: GatewaySettings,
        options: AppOptions | None = None,
        *,
        rig: Rig | None = None,
        backend: BackendClient | None = None,
    ) -> None:
        self.settings = settings
        self.options = opts = options or AppOptions()
        check_bind_host(opts.host, settings.development)
        problem = settings.serve_problem()
        if problem is not None:
            raise ConfigError(problem)
        if rig is not None:
            parts = RigParts(rig)
        else:
            parts = build_rig(
                opts.rig,
                seed=opts.seed,
                browser=opts.interactive,
                limits=self._gateway_limits(settings, opts, None),
            )
        rig = parts.rig
        self.rig_kind = parts.kind
        #: The simulated limbs' driver switch (None: a real rig, or a rig passed in).
        self.limb: DriverSwitch | None = parts.switch
        hooks = parts.hooks
        self.rig = rig
        # The envelope only narrows (DESIGN §1): the rig's hard limits (settings
        # ∩ what the firmware reports) bound everything a session may set.
        self.default_limits = self._gateway_limits(settings, opts, rig)
        self.hard_envelope = self.default_limits.envelope
        rig.send_limits(self.default_limits)  # before activate(): only stored, sent then
        self.engine = build_engine(rig, mode=opts.loop_mode, limits=self.default_limits)
        #: The rig's state and the protocol's events as LSL streams (None: off).
        self.lsl = build_lsl(self.engine, settings, opts.rig, enabled=opts.lsl)
        # Every simulator accepts limb input (the browser can take over the limb).
        self.interactive = self.rig_kind == "sim"
        self.mode: Mode | None = None
        self.direction: Direction | None = None
        self.pattern: Pattern | None = None
        self.outbox = Outbox(
            Path(settings.gateway_outbox),
            rejected_max_count=settings.gateway_rejected_max_count,
            rejected_max_bytes=settings.gateway_rejected_max_bytes,
        )
        # Tasks cut short by a crash of this process: kept, marked aborted, uploaded.
        self.journal = TaskJournal(Path(settings.gateway_outbox) / "inflight")
        recovered = recover_interrupted_tasks(self.journal, self.outbox)
        if recovered:
            log.warning("recovered %d task(s) interrupted by the last stop", len(recovered))
        # A session's end is told to the backend after its tasks are uploaded; one
        # the last process never ended (killed) is reported interrupted.
        self.reports = SessionReports(Path(settings.gateway_outbox) / "reports")
        self.reports.recover()
        self.runner = ProtocolRunner(
            self.engine,
            on_event=self._on_runner_event,
            on_task=self._on_task,
            hooks=_ModeHooks(self, hooks),
            countdown_s=opts.countdown_s,
            journal=self.journal,
            on_reference=self._on_runner_event,
            on_difficulty=self._on_runner_event,
        )
        self.backend: BackendClient | None = backend
        if self.backend is None and settings.uploads_enabled:
            assert settings.backend_url is not None and settings.rig_token is not None
            self.backend = BackendClient(settings.backend_url, settings.rig_token)
        self.uploader = (
            Uploader(self.outbox, self.backend, reports=self.reports) if self.backend else None
        )
        self.sync = (
            BackendSync(self.backend, self._heartbeat_state, interval_s=opts.heartbeat_interval_s)
            if self.backend
            else None
        )
        server_cfg = opts.server
        if not server_cfg.origins:
            server_cfg = replace(server_cfg, origins=settings.allowed_origins)
        auth = AuthPolicy(
            settings.development,
            settings.ticket_key_pem(),
            settings.gateway_ws_url,
            opts.ticket_clock,
        )
        self.limb_slot: LimbSlot | None = None
        self.server: StreamProcess | StreamServer
        if opts.stream_process:
            if opts.limb_slot and self.interactive and self.limb is not None:
                # limb_input never reaches this process: see gateway.stream.limbslot.
                self.limb_slot = LimbSlot.create()
                self.limb.attach_slot(self.limb_slot)
            self.server = StreamProcess(
                self.engine.ring,
                self.engine.dt_s,
                hello=self._hello,
                state=self._state,
                on_command=self._on_command,
                on_last_client_gone=self._on_last_client_gone,
                auth=auth,
                config=server_cfg,
                limb_slot=self.limb_slot,
                limb_context=self._limb_context,
            )
        else:
            self.server = StreamServer(
                self.engine.ring,
                self.engine.dt_s,
                hello=self._hello,
                state=self._state,
                on_command=self._on_command,
                on_last_client_gone=self._on_last_client_gone,
                auth=auth,
                config=server_cfg,
            )
        if self.lsl is not None:
            self._tee_markers()
        self._outbox_status = OutboxStatus()
        self._rejected = RejectedSummary()
        self._loop_health = LoopHealth()
        self._tasks: list[asyncio.Task[None]] = []
        #: start_protocol: which protocol, in which envelope, recorded where.
        self.sessions = SessionControl(
            self.engine,
            self.runner,
            self.server,
            default_limits=self.default_limits,
            backend=self.backend,
            sync=self.sync,
            reports=self.reports,
            uploader=self.uploader,
        )
        #: The range-of-motion check (issue 16): one at a time, never during a protocol.
        self.rom = RomCheckControl(self.engine, self.server, self.hard_envelope, limb=self.limb)
        #: Engine events → messages; the faults since the last reset.
        self.events = EventTranslator(self.engine.dt_s)
        self.tasks_stored = 0
        self.stopped = asyncio.Event()
        self.exit_code = 0
        self._done: asyncio.Event | None = None

    # ------------------------------------------------------------- lifecycle
    async def start(self) -> None:
        """Open the rig, start the RT thread, then listen."""
        opts = self.options
        try:
            # Synchronously, right before the RT thread starts: a serial rig's
            # firmware arms its 5 ms command watchdog at activation, so no
            # event-loop hop may sit between the two (start-up blocking of
            # the loop is harmless: nothing is listening yet).
            self.engine.open()
        except Exception as exc:
            with contextlib.suppress(Exception):
                self.engine.rig.finalize()
            if self.rig_kind == "serial":
                raise ConfigError(f"rig {self.options.rig}: {exc}") from None
            raise
        self.engine.start(realtime=opts.realtime, cpu=opts.cpu)
        if self.lsl is not None:
            self.lsl.start()  # its own thread: liblsl's start-up never holds this loop
        await self._refresh_outbox()
        self._refresh_loop_health()
        await self.server.start(opts.host, opts.port)
        self._tasks = [
            asyncio.create_task(self._pump(), name="engine-events"),
            asyncio.create_task(self._housekeeping(), name="housekeeping"),
        ]
        if self.uploader is not None:
            self._tasks.append(asyncio.create_task(self.uploader.run(), name="uploader"))
        if self.sync is not None:
            self._tasks.append(asyncio.create_task(self.sync.run(), name="backend-sync"))
        if self.backend is not None and not self.settings.development:
            self._tasks.append(asyncio.create_task(self._watch_logins(), name="login-watch"))
        if self.settings.development:
            log.warning(
                "DUET_ENV=development: websocket clients on loopback connect WITHOUT a ticket"
            )
        if self.uploader is None:
            log.warning(
                "uploads off (DUET_BACKEND_URL / DUET_RIG_TOKEN not set): finished "
                "tasks stay in %s",
                self.outbox.directory,
            )
        log.info(
            "gateway up: rig=%s%s loop=%s ws://%s:%d%s",
            self.rig_kind,
            " (interactive)" if self.interactive else "",
            self.engine.mode,
            opts.host,
            self.server.port,
            self.server.config.path,
        )

    @property
    def port(self) -> int:
        return self.server.port

    async def stop(self) -> None:
        """Stop the protocol, the server and the RT loop; leave the rig safe and finalized."""
        await self.sessions.stop(timeout_s=5.0)
        await self.rom.close()
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            with contextlib.suppress(asyncio.CancelledError):
                await task
        self._tasks = []
        await self.server.close()
        if self.lsl is not None:
            await asyncio.to_thread(self.lsl.close)  # pushes the markers still waiting
        # engine.close(): joins the RT thread, writes the safe command
        # (relay open, bridge off) and finalizes the rig.
        await asyncio.to_thread(self.engine.close)
        if self.limb_slot is not None:
            self.limb_slot.close()
            self.limb_slot = None
        if self.backend is not None:
            await self.backend.close()
        self.stopped.set()
        log.info("gateway stopped: %s", self.engine.stats.to_dict() | {"lateness_hist": "…"})

    async def run_until_signal(self, duration_s: float | None = None) -> int:
        """start(), run until SIGINT/SIGTERM, the RT loop dying, or ``duration_s``; stop()."""
        loop = asyncio.get_running_loop()
        done = asyncio.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(NotImplementedError, RuntimeError):
                loop.add_signal_handler(sig, done.set)
        self._done = done
        await self.start()
        try:
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(done.wait(), timeout=duration_s)
        finally:
            await self.stop()
        return self.exit_code

    # ---------------------------------------------------------------- state
    def server_push_state(self) -> None:
        self.server.push_state()

    def _hello(self, auth: AuthMode) -> HelloMessage:
        return HelloMessage(
            rig=self.rig_kind,
            gateway_version=gateway_version(),
            auth=auth,
            batch_hz=1.0 / self.server.config.batch_period_s,
        )

    def _state(self) -> StateMessage:
        eng = self.engine
        fault = eng.fault
        master = eng.controller.master
        return StateMessage(
            t=eng.ticks * eng.dt_s,
            rig_state=rig_lifecycle(eng.rig),
            fault=None
            if fault is None
            else self.events.state_fault(fault.reason, fault.code.label, fault.t_s, fault.detail),
            faults=list(self.events.faults) if fault is not None else [],
            master=master if master in (1, 2) else None,
            mode=self.mode,
            direction=self.direction,
            pattern=self.pattern,
            driver=self._driver(),
            protocol=self.runner.protocol_status(),
            outbox=self._outbox_status,
            loop=self._loop_health,
        )

    def _limb_context(self) -> dict[str, Any]:
        """What the websocket process needs to carry out ``limb_input`` itself
        (authorization and the checks of the ``limb_input`` command, gateway.commands)."""
        return {
            "session": self.sessions.session_id,
            "interactive": self.interactive and self.limb is not None,
            "active_side": self.active_side(),
            "driver": self._driver(),
        }

    def _driver(self) -> Literal["virtual", "browser"] | None:
        # The switch itself is the one truth (limb_input also hands it over).
        return self.limb.driver if self.limb is not None else None

    def _heartbeat_state(self) -> dict[str, Any]:
        return {
            "gateway_version": gateway_version(),
            "rig_state": rig_lifecycle(self.engine.rig),
            "outbox_count": self._outbox_status.count,
            "outbox_oldest_s": self._outbox_status.oldest_age_s,
            "active_session_id": self.sessions.session_id,
            # What the backend refused, with its reasons: staff see it in the console.
            "rejected_count": self._rejected.count,
            "rejected_bytes": self._rejected.bytes,
            "rejected_evicted": self._rejected.evicted,
            "rejected": [
                {
                    "task_id": r.task_id,
                    "session_id": r.session_id,
                    "reason": r.reason,
                    "rejected_at": datetime.fromtimestamp(r.rejected_at, UTC).isoformat(),
                    "size_bytes": r.size_bytes,
                }
                for r in self._rejected.items
            ],
            # The faults since the last reset (the backend keeps the last report).
            "detail": {
                "rig": self.rig_kind,
                "protocol": self.runner.status.status,
                "faults": [f.model_dump(mode="json") for f in self.events.faults],
                # The rig's hard limits (settings ∩ firmware): the backend
                # schedules sessions inside them.
                "position_limits_deg": self.hard_envelope.to_deg(),
            },
        }

    async def _refresh_outbox(self) -> None:
        # Outbox.status() globs and parses sidecars: disk I/O, off the loop.
        st = await asyncio.to_thread(self.outbox.status)
        self._rejected = await asyncio.to_thread(self.outbox.rejected_summary)
        self._outbox_status = OutboxStatus(
            count=st.count, oldest_age_s=st.oldest_age_s, rejected=st.rejected
        )

    def _refresh_loop_health(self) -> None:
        stats = self.engine.stats
        p99 = stats.percentile_s(99) * 1e3 if stats.ticks else None
        self._loop_health = LoopHealth(
            ticks=stats.ticks,
            overruns=stats.overruns,
            lateness_p99_ms=p99,
            comms=comms_counters(self.engine.rig.link_counters()),
        )

    async def _housekeeping(self) -> None:
        while True:
            await asyncio.sleep(self.options.housekeeping_period_s)
            try:
                await self._refresh_outbox()
                self._refresh_loop_health()
            except Exception:  # pragma: no cover
                log.exception("housekeeping failed")
            if not self.engine.running and self.engine.crash is not None:
                log.error("tick thread died (%r): stopping the gateway", self.engine.crash)
                self.exit_code = 1
                if self._done is not None:
                    self._done.set()
                return

    # ---------------------------------------------------------------- events
    async def _pump(self) -> None:
        """Engine events → messages, within a few ms of the tick that raised them."""
        events = self.engine.events
        while True:
            while events:
                self._on_engine_event(events.popleft())
            await asyncio.sleep(self.options.pump_period_s)

    def _on_engine_event(self, ev: EngineEvent) -> None:
        out = self.events.translate(ev)
        for message in out.messages:
            self.server.broadcast(message)
        if out.log is not None:
            log.log(logging.getLevelName(out.log[0].upper()), "%s", out.log[1])
        if out.state_changed:
            self.server.push_state()

    def _on_last_client_gone(self) -> None:
        """Nobody can see the target or reach the stop button: free the handles.

        A task in progress is cut short (kept, marked) and the protocol pauses;
        the therapist resumes it once a view is back.
        """
        if self.runner.status.status == "running":
            log.warning("last viewer disconnected: pausing the protocol (handles free)")
            self.runner.pause("paused: the training view lost its connection")

    def _on_runner_event(self, message: BaseModel) -> None:
        self.server.broadcast(message)
        self.server.push_state()

    def _tee_markers(self) -> None:
        """Every event the browsers get (runner, engine, commands) is also an LSL
        marker, unchanged, stamped with its tick (``t`` is tick·dt)."""
        send = self.server.broadcast

        def broadcast(message: BaseModel) -> None:
            send(message)
            if self.lsl is not None and isinstance(message, EventMessage | FaultMessage):
                fields = message.model_dump(mode="json", exclude_none=True)
                if self.sessions.session_id is not None:
                    fields["session_id"] = self.sessions.session_id
                self.lsl.marker(fields, round(message.t / self.engine.dt_s))

        self.server.broadcast = broadcast  # type: ignore[method-assign]

    async def _on_task(self, task: FinishedTask) -> None:
        # Parquet encoding and the fsync'd outbox write take tens of ms: a worker
        # thread keeps the event loop's 20 ms cadence.
        body, problem = await asyncio.to_thread(encode_task, task.metadata, task.channels)
        task_id = str(task.metadata["task_id"])
        session_id = task.metadata.get("session_id")
        if problem is not None:
            # A gateway bug, not the subject's: keep the run for a human, never upload it.
            log.error("task %s breaks the upload contract, kept in rejected/: %s", task_id, problem)
        await asyncio.to_thread(
            functools.partial(
                self.outbox.put,
                task_id,
                body,
                session_id if isinstance(session_id, str) else None,
                rejected_reason=problem,
            )
        )
        self.tasks_stored += 1
        log.info(
            "task %s (%s, %s) in the outbox: %d bytes, score %s",
            task_id,
            task.metadata.get("kind"),
            task.metadata.get("status"),
            len(body),
            task.score,
        )
        if self.uploader is not None:
            self.uploader.notify()
        await self._refresh_outbox()
        self.server.push_state()

    async def _watch_logins(self) -> None:
        """Close the websockets of logins that have ended (signed out, deactivated).

        Every ``ticket_check_interval_s`` the open sockets' ticket ``sid`` claims go to
        the backend (rig-authenticated); those it says have ended are closed with
        4410. On this event loop, never the RT thread. An unreachable backend closes
        nothing here: such sockets still close when their ticket expires, since
        renewing one needs the backend.
        """
        assert self.backend is not None
        interval = self.settings.ticket_check_interval_s
        failing = False
        while True:
            await asyncio.sleep(interval)
            sids = self.server.open_logins()
            if not sids:
                continue
            try:
                ended = await self.backend.ended_logins(sorted(sids))
            except (httpx.HTTPError, ValueError) as exc:
                if not failing:
                    log.warning("cannot check websocket logins with the backend: %s", exc)
                failing = True
                continue
            failing = False
            if ended & sids:
                log.info("closing the websockets of %d ended login(s)", len(ended & sids))
                self.server.end_logins(ended & sids)

    # -------------------------------------------------------------- commands
    async def _on_command(self, client: ClientInfo, msg: ClientMessage) -> BaseModel | None:
        return await dispatch(self, client, msg)

    def active_side(self) -> int:
        """The limb the direction makes active (the one ``limb_input`` may drive);
        during a range-of-motion check, the checked handle."""
        from gateway.rig.sim.subject import active_terminal

        checked = self.rom.active_terminal()
        if checked is not None:
            return checked

        return active_terminal(self.direction or "left-to-right")

    @staticmethod
    def _gateway_limits(
        settings: GatewaySettings, opts: AppOptions, rig: Rig | None
    ) -> SafetyLimits:
        """The rig's limits outside a session: settings ∩ firmware ∩ ``opts.limits``.

        ``opts.limits`` (tests, tools) may narrow the position limits and sets
        the other limits; it never widens the rig's.
        """
        base = opts.limits or SafetyLimits()
        try:
            env = intersect(
                [
                    ("rig limits (DUET_RIG_POSITION_*_DEG)", settings.rig_envelope),
                    ("firmware limits", rig.hard_limits if rig is not None else None),
                    ("gateway default limits", base.envelope),
                ]
            )
        except EnvelopeError as exc:
            raise ConfigError(f"position limits: {exc}") from None
        return base.with_envelope(env)
