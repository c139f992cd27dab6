"""TickEngine: one 1 kHz tick = read → estimate → control → safety → write → publish.

DESIGN §1: the real-time thread does no I/O, takes no lock shared with slow
code and allocates almost nothing. Everything slower talks to it through

* ``submit(command)`` — a ``collections.deque`` (append/popleft are atomic
  under the GIL) drained at the start of each tick: e-stop, reset, drive
  mode, fixed master, limits, limb input, reference load, task start/stop;
* ``ring`` — a preallocated :class:`~gateway.loop.ring.TickRing` of
  :class:`~gateway.loop.ring.TickRecord` rows that the websocket and recorder
  read from their own threads;
* ``events`` — a bounded deque of :class:`EngineEvent` (fault, reset, task).

A task's reference is converted to plain Python lists *before* the task
(:meth:`PreparedReference.from_reference`, called off the RT thread) and
indexed by tick while the task runs.

Order within a tick: the controller computes the requested duty from the
estimates, then the supervisor gates it (SPEC §3: checked every tick before
the command leaves), then the rig applies it; the record holds what the rig
applied (DESIGN §5).
"""

from __future__ import annotations

import enum
import gc
import logging
import math
import sys
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

from contracts.defaults import TICK_S
from gateway.control.controller import (
    ControllerGains,
    ControllerOptions,
    MasterSide,
    MasterSlaveController,
)
from gateway.control.estimator import CountsEstimator
from gateway.control.safety import Estimates, Fault, FaultCode, SafetyLimits, SafetySupervisor
from gateway.loop.clock import Clock, WallClock
from gateway.loop.ring import (
    FLAG_ASSISTED,
    FLAG_BRIDGE,
    FLAG_MOVING,
    FLAG_RELAY,
    FLAG_TASK,
    TickRing,
)
from gateway.loop.rt import RealtimeStatus, try_realtime
from gateway.loop.scheduler import LoopMode, OverrunStats, Scheduler
from gateway.rig.base import SAFE_COMMAND, Command, Rig, RigState

__all__ = [
    "DriveMode",
    "EStop",
    "EngineCommand",
    "EngineEvent",
    "LimbInput",
    "LoadReference",
    "PreparedReference",
    "ReferenceArrays",
    "Reset",
    "SetDriveMode",
    "SetFixedMaster",
    "SetLimits",
    "StartTask",
    "StopTask",
    "TickEngine",
]

log = logging.getLogger("gateway.engine")

_NAN = math.nan


class DriveMode(enum.StrEnum):
    """What the loop does with the motors (all gated by the supervisor).

    * ``free``: relay open, bridge off — sensing only, both handles free.
    * ``coupled``: relay closed, bridge enabled at α = 0 — the passive
      master–slave coupling without supplementary energy ([LI] §3.3.4A).
    * ``assisted``: relay closed, bridge enabled, α from the Eq. 14–15 controller.
    """

    FREE = "free"
    COUPLED = "coupled"
    ASSISTED = "assisted"


_FREE_CMD = Command(duty=0.0, bridge_enabled=False, relay_closed=False)
_COUPLED_CMD = Command(duty=0.0, bridge_enabled=True, relay_closed=True)


# ----------------------------------------------------------------- references
class ReferenceArrays(Protocol):
    """What the engine needs of ``training.reference.Reference`` (SI arrays)."""

    @property
    def t_s(self) -> Any: ...
    @property
    def theta_ref_rad(self) -> Any: ...
    @property
    def omega_ref_rad_s(self) -> Any: ...
    @property
    def theta_upper_rad(self) -> Any: ...
    @property
    def theta_lower_rad(self) -> Any: ...


@dataclass(frozen=True, slots=True)
class PreparedReference:
    """A reference as plain Python lists, indexed by task tick in the RT thread.

    Indexing a numpy array per tick yields numpy scalars (slow, allocating);
    ``list[float]`` indexing is a pointer fetch.
    """

    theta_ref: list[float]
    omega_ref: list[float]
    upper: list[float]
    lower: list[float]
    name: str = ""

    def __len__(self) -> int:
        return len(self.theta_ref)

    @classmethod
    def from_reference(cls, ref: ReferenceArrays, name: str = "") -> PreparedReference:
        """Convert (off the RT thread). Arrays must have equal length ≥ 1."""
        cols = [
            [float(x) for x in ref.theta_ref_rad],
            [float(x) for x in ref.omega_ref_rad_s],
            [float(x) for x in ref.theta_upper_rad],
            [float(x) for x in ref.theta_lower_rad],
        ]
        n = len(cols[0])
        if n == 0 or any(len(c) != n for c in cols):
            raise ValueError("reference arrays must be non-empty and of equal length")
        return cls(cols[0], cols[1], cols[2], cols[3], name)


# ------------------------------------------------------------------- commands
@dataclass(frozen=True, slots=True)
class EStop:
    source: str = "ui"


@dataclass(frozen=True, slots=True)
class Reset:
    """Therapist reset of a latched fault (accepted only at rest inside limits)."""


@dataclass(frozen=True, slots=True)
class SetDriveMode:
    mode: DriveMode


@dataclass(frozen=True, slots=True)
class SetFixedMaster:
    side: MasterSide | None


@dataclass(frozen=True, slots=True)
class SetLimits:
    limits: SafetyLimits


@dataclass(frozen=True, slots=True)
class LimbInput:
    """Browser input for the interactive simulated limb (forwarded to the sink)."""

    position_rad: float | None = None
    velocity_rad_s: float | None = None


@dataclass(frozen=True, slots=True)
class LoadReference:
    reference: PreparedReference


@dataclass(frozen=True, slots=True)
class StartTask:
    """Start indexing the loaded reference from its first sample at the next tick."""


@dataclass(frozen=True, slots=True)
class StopTask:
    """Stop the running task early (the event says it was cut short)."""


EngineCommand = (
    EStop
    | Reset
    | SetDriveMode
    | SetFixedMaster
    | SetLimits
    | LimbInput
    | LoadReference
    | StartTask
    | StopTask
)


@dataclass(frozen=True, slots=True)
class EngineEvent:
    """Something the asyncio side should know about (appended by the RT thread)."""

    kind: str  # fault | reset_accepted | reset_refused | task_started | task_finished | ...
    tick: int
    t_s: float
    data: dict[str, Any] = field(default_factory=dict)


LimbSink = Callable[..., None]


# --------------------------------------------------------------------- engine
class TickEngine:
    """Composes rig, estimators, controller and supervisor into one tick.

    Parameters
    ----------
    rig:
        Any :class:`~gateway.rig.base.Rig`; ``open()`` configures and
        activates it if needed.
    mode:
        How the loop is paced. It also decides comms-loss checking: only a
        device-clocked rig has a link that can be lost (SPEC §3).
    clock:
        Host clock (pacing, and ``now`` for the comms check when
        device-clocked). Simulated runs use tick·dt as engine time, so they
        are deterministic whatever the host does.
    """

    def __init__(
        self,
        rig: Rig,
        *,
        dt_s: float = TICK_S,
        mode: LoopMode = LoopMode.FAST,
        clock: Clock | None = None,
        limits: SafetyLimits | None = None,
        gains: ControllerGains | None = None,
        controller_options: ControllerOptions | None = None,
        velocity_cutoff_hz: float = 100.0,
        accel_window_s: float = 0.020,
        counts_modulus: int | None = None,
        drive_mode: DriveMode = DriveMode.FREE,
        ring_capacity: int = 1 << 16,
        supply_voltage_v: float | None = None,
        limb_input_sink: LimbSink | None = None,
        max_commands_per_tick: int = 16,
        freeze_gc: bool = True,
    ) -> None:
        if dt_s <= 0.0:
            raise ValueError(f"dt_s must be > 0, got {dt_s}")
        self.rig = rig
        self.dt_s = float(dt_s)
        self.mode = LoopMode(mode)
        self.clock: Clock = clock if clock is not None else WallClock()
        n1, n2 = rig.gear_ratios
        kw: dict[str, Any] = {
            "velocity_cutoff_hz": velocity_cutoff_hz,
            "accel_window_s": accel_window_s,
            "counts_modulus": counts_modulus,
        }
        self.estimator_1 = CountsEstimator(n1, self.dt_s, **kw)
        self.estimator_2 = CountsEstimator(n2, self.dt_s, **kw)
        self.controller = MasterSlaveController(gains, self.dt_s, controller_options)
        self.supervisor = SafetySupervisor(limits, check_comms=self.mode is LoopMode.DEVICE_CLOCKED)
        self.estimates = Estimates()
        self.ring = TickRing(ring_capacity)
        self.stats = OverrunStats()
        self.events: deque[EngineEvent] = deque(maxlen=4096)
        self._commands: deque[EngineCommand] = deque()
        self._max_cmds = max_commands_per_tick
        self.freeze_gc = freeze_gc
        self.supply_voltage_v = (
            rig.supply_voltage_v if supply_voltage_v is None else supply_voltage_v
        )
        self.limb_input_sink = limb_input_sink
        self._drive = DriveMode(drive_mode)
        self._ctl_live = False
        self._faults_reported = 0  # of supervisor.faults, since the last reset
        self._reference: PreparedReference | None = None
        self._task_running = False
        self._task_tick = 0
        self._last_seq: int | None = None
        self._pending_reset = False
        self.ticks = 0
        self.t_s = 0.0
        self._cols: tuple[Any, ...] = tuple(self.ring.arrays.values())
        self._count_cell = self.ring.count_cell
        self._ring_capacity = self.ring.capacity
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.realtime: RealtimeStatus | None = None
        self.crash: BaseException | None = None

    # ------------------------------------------------------------ asyncio side
    def submit(self, command: EngineCommand) -> None:
        """Queue a command for the RT thread (any thread; never blocks)."""
        self._commands.append(command)

    def estop(self, source: str = "ui") -> None:
        """E-stop without waiting for the queue: trips at the next check."""
        self.supervisor.estop(source)

    @property
    def fault(self) -> Fault | None:
        return self.supervisor.fault

    @property
    def drive_mode(self) -> DriveMode:
        return self._drive

    @property
    def task_running(self) -> bool:
        return self._task_running

    def open(self) -> None:
        """Configure and activate the rig (lifecycle, DESIGN §5)."""
        if self.rig.state is RigState.UNCONFIGURED:
            self.rig.configure()
        if self.rig.state is RigState.INACTIVE:
            self.rig.activate()

    def close(self) -> None:
        """Leave the rig safe and finalized."""
        self.stop()
        self.rig.finalize()

    # ---------------------------------------------------------------- running
    def run(
        self, max_ticks: int | None = None, stop: threading.Event | None = None
    ) -> OverrunStats:
        """Run the loop in the calling thread (tests, batch simulation)."""
        sched = Scheduler(self.dt_s, self.mode, self.clock, self.stats)
        return sched.run(self.tick, max_ticks=max_ticks, stop=stop)

    def freeze_heap(self) -> None:
        """Exclude every object alive now from cyclic GC scans (``gc.freeze``).

        A gen-2 collection traverses every tracked container — the subject's
        precomputed plans, references, numpy-free lists of 70,000 floats — and
        lands inside some tick: it roughly doubled the tick's p99 CPU time in
        the bench. Frozen objects are still freed by reference counting; only
        cyclic garbage among them would linger. O(1); called at start and
        whenever a reference is loaded.
        """
        if self.freeze_gc:
            gc.freeze()

    def start(self, *, realtime: bool = True, cpu: int | None = None) -> None:
        """Run the loop in a background thread until :meth:`stop`."""
        if self._thread is not None and self._thread.is_alive():
            raise RuntimeError("engine already running")
        self._stop.clear()
        if self.freeze_gc:
            gc.collect()  # once, off the RT thread: start from a clean heap
            self.freeze_heap()
        # A thread waiting for the GIL is let in only every switch interval
        # (5 ms by default, far longer than a tick): the tick thread waking
        # from its sleep while asyncio computes would wait that long.
        sys.setswitchinterval(min(sys.getswitchinterval(), 2.5e-4))
        self._thread = threading.Thread(
            target=self._thread_main, args=(realtime, cpu), name="gateway-tick", daemon=True
        )
        self._thread.start()

    def stop(self, timeout_s: float = 2.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
            self._thread = None

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def _thread_main(self, realtime: bool, cpu: int | None) -> None:
        if realtime and self.mode is not LoopMode.FAST:
            self.realtime = try_realtime(cpu=cpu)
        try:
            self.run(stop=self._stop)
        except BaseException as exc:  # the loop must never die with the bridge on
            self.crash = exc
            log.exception("tick thread crashed; rig set safe")
            self._emergency_safe()
            return
        if self.mode is LoopMode.DEVICE_CLOCKED:
            # A real rig must not hold the last command once nobody ticks (its
            # watchdog would open the relay 5 ms later anyway; do it now). The
            # simulator is left alone: a write would advance its physics.
            self._emergency_safe()

    def _emergency_safe(self) -> None:
        try:
            if self.rig.state in (RigState.ACTIVE, RigState.INACTIVE):
                self.rig.write(SAFE_COMMAND)
        except Exception:  # pragma: no cover - best effort on the way down
            log.exception("could not write the safe command")

    # ------------------------------------------------------------------- tick
    def tick(self, lateness_s: float = 0.0) -> None:
        """One control period. Called by the scheduler; public for tests."""
        if self._commands:
            self._drain_commands()
        rig = self.rig
        sample = rig.read()
        tick = self.ticks
        # The acquisition time of this tick's sample (gateway.lsl stamps with it);
        # device-clocked, it is also the supervisor's now.
        host_t = self.clock.now()
        th1, w1, a1 = self.estimator_1.update(sample.counts_1)
        th2, w2, a2 = self.estimator_2.update(sample.counts_2)
        est = self.estimates
        est.theta_1, est.omega_1, est.accel_1 = th1, w1, a1
        est.theta_2, est.omega_2, est.accel_2 = th2, w2, a2

        seq = sample.seq
        last = self._last_seq
        if last is not None and seq > last + 1:
            # Device-clocked: frames the host never saw are skipped periods.
            self.stats.skipped += seq - last - 1
        self._last_seq = seq
        now = host_t if self.mode is LoopMode.DEVICE_CLOCKED else tick * self.dt_s
        self.t_s = now

        if self._pending_reset:
            self._do_reset(now, sample)

        sup = self.supervisor
        drive = self._drive
        ctl = self.controller
        if sup.fault is None and drive is DriveMode.ASSISTED:
            duty = ctl.update(th1, w1, th2, w2)
            self._ctl_live = True
            # Positional: ~0.4 µs cheaper than keywords on a frozen dataclass.
            requested = Command(duty, True, True)
        else:
            if self._ctl_live:
                ctl.reset()  # no stale integral when assistance resumes
                self._ctl_live = False
            requested = _COUPLED_CMD if drive is DriveMode.COUPLED else _FREE_CMD
        allowed = sup.check_tick(now, th1, w1, a1, th2, w2, a2, sample, requested)
        if len(sup.faults) != self._faults_reported:
            self._report_faults(tick, now)
        applied = rig.write(allowed)

        # Reference indexed by task tick.
        flags = 0
        ref = self._reference
        if self._task_running and ref is not None:
            i = self._task_tick
            th_ref, w_ref = ref.theta_ref[i], ref.omega_ref[i]
            up, lo = ref.upper[i], ref.lower[i]
            flags |= FLAG_TASK
            i += 1
            self._task_tick = i
            if i >= len(ref.theta_ref):
                self._task_running = False
                self.events.append(
                    EngineEvent("task_finished", tick, now, {"name": ref.name, "samples": i})
                )
        else:
            th_ref = w_ref = up = lo = _NAN

        if applied.relay_closed:
            flags |= FLAG_RELAY
        if applied.bridge_enabled:
            flags |= FLAG_BRIDGE
        if ctl.moving:
            flags |= FLAG_MOVING
        if drive is DriveMode.ASSISTED and sup.fault is None:
            flags |= FLAG_ASSISTED
        master = ctl.master
        fault = sup.fault
        tq1 = sample.torque_1_nm
        tq2 = sample.torque_2_nm
        duty_out = applied.duty if applied.bridge_enabled else 0.0

        count_cell = self._count_cell
        row = count_cell[0]
        j = row % self._ring_capacity
        (
            c_tick, c_t, c_th1, c_th2, c_w1, c_w2, c_a1, c_a2, c_i, c_duty, c_esup,
            c_tq1, c_tq2, c_ref, c_wref, c_up, c_lo, c_master, c_fault, c_status,
            c_flags, c_late, c_host,
        ) = self._cols  # fmt: skip
        c_tick[j] = tick
        c_t[j] = sample.t_s
        c_th1[j] = th1
        c_th2[j] = th2
        c_w1[j] = w1
        c_w2[j] = w2
        c_a1[j] = a1
        c_a2[j] = a2
        c_i[j] = sample.loop_current_a
        c_duty[j] = duty_out
        c_esup[j] = duty_out * self.supply_voltage_v
        c_tq1[j] = _NAN if tq1 is None else tq1
        c_tq2[j] = _NAN if tq2 is None else tq2
        c_ref[j] = th_ref
        c_wref[j] = w_ref
        c_up[j] = up
        c_lo[j] = lo
        c_master[j] = 0 if master is None else master
        c_fault[j] = 0 if fault is None else int(fault.code)
        c_status[j] = int(sample.status)
        c_flags[j] = flags
        c_late[j] = lateness_s
        c_host[j] = host_t
        count_cell[0] = row + 1  # publish: after the row is complete
        self.ticks = tick + 1

    def _report_faults(self, tick: int, now: float) -> None:
        """One ``fault`` event per new fault: the latched one and every one after it
        (``while_latched``), so a later fault is never swallowed by the first."""
        faults = self.supervisor.faults
        for i in range(self._faults_reported, len(faults)):
            fault = faults[i]
            self.events.append(
                EngineEvent(
                    "fault",
                    tick,
                    now,
                    {
                        "code": fault.code.label,
                        "reason": fault.reason,
                        "detail": fault.detail,
                        "while_latched": i > 0,
                    },
                )
            )
        self._faults_reported = len(faults)

    def _do_reset(self, now: float, sample: Any) -> None:
        self._pending_reset = False
        sup = self.supervisor
        if sup.request_reset(now, self.estimates, sample):
            self._faults_reported = 0
            self.controller.reset()
            self._ctl_live = False
            self.events.append(EngineEvent("reset_accepted", self.ticks, now))
        else:
            self.events.append(
                EngineEvent("reset_refused", self.ticks, now, {"reason": sup.last_refusal})
            )

    def _drain_commands(self) -> None:
        cmds = self._commands
        for _ in range(self._max_cmds):
            if not cmds:
                return
            cmd = cmds.popleft()
            if isinstance(cmd, EStop):
                self.supervisor.estop(cmd.source)
            elif isinstance(cmd, Reset):
                # Evaluated after this tick's estimates exist (needs |ω|, θ).
                self._pending_reset = True
            elif isinstance(cmd, SetDriveMode):
                self._drive = DriveMode(cmd.mode)
            elif isinstance(cmd, SetFixedMaster):
                self.controller.set_fixed_master(cmd.side)
            elif isinstance(cmd, SetLimits):
                self.supervisor.set_limits(cmd.limits)
            elif isinstance(cmd, LimbInput):
                sink = self.limb_input_sink
                if sink is not None:
                    sink(position_rad=cmd.position_rad, velocity_rad_s=cmd.velocity_rad_s)
            elif isinstance(cmd, LoadReference):
                if self._task_running:
                    self._finish_task_early()
                self._reference = cmd.reference
                self.freeze_heap()  # the new plan must not be scanned mid-task
            elif isinstance(cmd, StartTask):
                if self._reference is None:
                    self.events.append(
                        EngineEvent("error", self.ticks, self.t_s, {"reason": "no reference"})
                    )
                else:
                    self._task_running = True
                    self._task_tick = 0
                    self.events.append(
                        EngineEvent(
                            "task_started",
                            self.ticks,
                            self.t_s,
                            {"name": self._reference.name, "samples": len(self._reference)},
                        )
                    )
            elif isinstance(cmd, StopTask) and self._task_running:
                self._finish_task_early()

    def _finish_task_early(self) -> None:
        self._task_running = False
        self.events.append(
            EngineEvent(
                "task_finished",
                self.ticks,
                self.t_s,
                {"samples": self._task_tick, "cut_short": True},
            )
        )


#: For type checkers and readers: fault codes published in the ring.
FAULT_CODES = {c.value: c.label for c in FaultCode}
