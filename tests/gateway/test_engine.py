"""TickEngine: composition, command queue, reference indexing, trips, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gateway.control.safety import FaultCode, SafetyLimits
from gateway.engine import (
    DriveMode,
    EStop,
    LimbInput,
    LoadReference,
    PreparedReference,
    Reset,
    SetDriveMode,
    SetFixedMaster,
    SetLimits,
    StartTask,
    StopTask,
    TickEngine,
)
from gateway.loop import FakeClock, LoopMode
from gateway.loop.ring import FLAG_ASSISTED, FLAG_RELAY, FLAG_TASK
from gateway.rig.base import COUNTS_PER_MOTOR_REV, Command, Rig, SensorSample, StatusBits
from tests.support.waiting import eventually

COUNTS_PER_RAD = COUNTS_PER_MOTOR_REV * 66.0 / (2 * math.pi)


class ScriptRig(Rig):
    """Scripted sensor frames; records what it was told to apply."""

    def __init__(self) -> None:
        super().__init__()
        self.seq = 0
        self.theta_1 = 0.0
        self.theta_2 = 0.0
        self.omega = 0.0  # both terminals move at this speed, rad/s
        self.current = 0.0
        self.status = StatusBits.NONE
        self.stale = False  # device link dead: same frame again
        self.applied: list[Command] = []
        self.t = 0.0

    def _read(self) -> SensorSample:
        if not self.stale:
            self.seq += 1
            self.theta_1 += self.omega * 1e-3
            self.theta_2 += self.omega * 1e-3
        return SensorSample(
            seq=self.seq,
            t_s=self.seq * 1e-3,
            counts_1=math.floor(self.theta_1 * COUNTS_PER_RAD),
            counts_2=math.floor(self.theta_2 * COUNTS_PER_RAD),
            loop_current_a=self.current,
            status=self.status,
        )

    def _write(self, command: Command) -> Command:
        self.applied.append(command)
        return command


def make(drive: DriveMode = DriveMode.ASSISTED, **kw: object) -> tuple[TickEngine, ScriptRig]:
    rig = ScriptRig()
    rig.theta_1 = rig.theta_2 = math.radians(20.0)
    eng = TickEngine(rig, drive_mode=drive, **kw)  # type: ignore[arg-type]
    eng.open()
    return eng, rig


def test_assisted_tick_closes_the_loop_and_publishes() -> None:
    eng, rig = make()
    eng.run(max_ticks=5)
    assert rig.applied[-1].relay_closed and rig.applied[-1].bridge_enabled
    rec = eng.ring.latest()
    assert rec is not None and rec.tick == 4
    assert rec.theta_1_rad == pytest.approx(math.radians(20.0), abs=1e-4)
    assert rec.flags & FLAG_RELAY and rec.flags & FLAG_ASSISTED
    assert math.isnan(rec.theta_ref_rad) and math.isnan(rec.torque_1_nm)


def test_estop_from_queue_trips_in_that_tick() -> None:
    eng, rig = make()
    eng.run(max_ticks=3)
    eng.submit(EStop("keyboard"))
    eng.run(max_ticks=1)
    assert not rig.applied[-1].relay_closed and not rig.applied[-1].bridge_enabled
    rec = eng.ring.latest()
    assert rec is not None and rec.fault_code == FaultCode.ESTOP and not rec.flags & FLAG_RELAY
    assert eng.fault is not None and "keyboard" in eng.fault.reason
    assert [e.kind for e in eng.events] == ["fault"]


def test_reset_refused_while_moving_then_accepted_at_rest() -> None:
    eng, rig = make()
    rig.omega = math.radians(20.0)
    eng.run(max_ticks=50)
    eng.estop()
    eng.run(max_ticks=1)
    eng.submit(Reset())
    eng.run(max_ticks=1)
    assert eng.events[-1].kind == "reset_refused" and "moving" in eng.events[-1].data["reason"]
    rig.omega = 0.0
    eng.run(max_ticks=100)  # the velocity estimate settles
    eng.submit(Reset())
    eng.run(max_ticks=1)
    assert eng.events[-1].kind == "reset_accepted" and eng.fault is None
    assert rig.applied[-1].relay_closed


def test_hardware_status_bits_trip() -> None:
    eng, rig = make()
    eng.run(max_ticks=2)
    rig.status = StatusBits.FIRMWARE_FAULT
    eng.run(max_ticks=1)
    assert eng.fault is not None and eng.fault.code is FaultCode.FIRMWARE
    assert not rig.applied[-1].relay_closed


def test_comms_loss_only_when_device_clocked() -> None:
    clock = FakeClock()
    eng, rig = make(mode=LoopMode.DEVICE_CLOCKED, clock=clock)
    for _ in range(3):
        clock.advance(1e-3)
        eng.tick()
    rig.stale = True
    for _ in range(3):  # 3 ms without a fresh frame: still allowed
        clock.advance(1e-3)
        eng.tick()
    assert eng.fault is None
    clock.advance(1e-3)
    eng.tick()
    assert eng.fault is not None and eng.fault.code is FaultCode.COMMS

    sim, srig = make(mode=LoopMode.SELF_CLOCKED, clock=FakeClock())
    srig.stale = True
    for _ in range(50):
        sim.tick()
    assert sim.fault is None  # self-clocked: a stall is an overrun, never a fault


def test_missed_device_frames_count_as_skipped() -> None:
    eng, rig = make(mode=LoopMode.DEVICE_CLOCKED, clock=FakeClock())
    eng.tick()
    rig.seq += 4  # four frames the host never saw
    eng.tick()
    assert eng.stats.skipped == 4


def test_reference_is_indexed_by_tick_and_task_finishes() -> None:
    eng, _rig = make(DriveMode.FREE)
    n = 25
    ref = PreparedReference(
        theta_ref=[0.01 * k for k in range(n)],
        omega_ref=[10.0] * n,
        upper=[0.01 * k + 0.02 for k in range(n)],
        lower=[0.01 * k - 0.02 for k in range(n)],
        name="t1",
    )
    eng.submit(LoadReference(ref))
    eng.submit(StartTask())
    eng.run(max_ticks=40)
    cols = eng.ring.read_since(0).columns
    task = (cols["flags"] & FLAG_TASK) != 0
    assert task.sum() == n
    assert cols["theta_ref_rad"][:n].tolist() == pytest.approx(ref.theta_ref)
    assert np.isnan(cols["theta_ref_rad"][n:]).all()
    kinds = [e.kind for e in eng.events]
    assert kinds == ["task_started", "task_finished"]
    assert eng.events[-1].data["samples"] == n and not eng.task_running


def test_reference_from_numpy_arrays_and_early_stop() -> None:
    class Ref:
        t_s = np.arange(100) * 1e-3
        theta_ref_rad = np.linspace(0, 1, 100)
        omega_ref_rad_s = np.ones(100)
        theta_upper_rad = theta_ref_rad + 0.035
        theta_lower_rad = theta_ref_rad - 0.035

    prepared = PreparedReference.from_reference(Ref())
    assert isinstance(prepared.theta_ref[3], float) and len(prepared) == 100
    eng, _ = make(DriveMode.FREE)
    eng.submit(LoadReference(prepared))
    eng.submit(StartTask())
    eng.run(max_ticks=10)
    eng.submit(StopTask())
    eng.run(max_ticks=1)
    assert eng.events[-1].kind == "task_finished" and eng.events[-1].data["cut_short"]


def test_drive_modes_and_commands() -> None:
    eng, rig = make(DriveMode.FREE)
    eng.run(max_ticks=2)
    assert not rig.applied[-1].relay_closed
    eng.submit(SetDriveMode(DriveMode.COUPLED))
    eng.run(max_ticks=1)
    assert rig.applied[-1] == Command(duty=0.0, bridge_enabled=True, relay_closed=True)
    eng.submit(SetFixedMaster(2))
    eng.submit(SetDriveMode(DriveMode.ASSISTED))
    eng.run(max_ticks=1)
    assert eng.controller.master == 2
    seen: list[dict[str, float | None]] = []
    eng.limb_input_sink = lambda **kw: seen.append(kw)
    eng.submit(LimbInput(velocity_rad_s=0.5))
    eng.submit(SetLimits(SafetyLimits.from_rom_deg(0.0, 10.0)))  # 20° is now outside
    eng.run(max_ticks=1)
    assert seen == [{"position_rad": None, "velocity_rad_s": 0.5}]
    assert eng.fault is not None and eng.fault.code is FaultCode.POSITION


def test_crash_in_tick_leaves_the_rig_safe() -> None:
    eng, rig = make()
    eng.run(max_ticks=2)

    def boom() -> SensorSample:
        raise RuntimeError("driver died")

    rig._read = boom  # type: ignore[method-assign]
    eng._thread_main(realtime=False, cpu=None)
    assert isinstance(eng.crash, RuntimeError)
    assert rig.applied[-1] == Command()  # relay open, bridge off


def test_threaded_start_stop() -> None:
    eng, _rig = make(mode=LoopMode.SELF_CLOCKED)
    eng.start(realtime=False)
    assert eng.running
    try:
        eventually(lambda: eng.ticks >= 3, "three ticks", interval_s=0.001)
    finally:
        eng.stop()
    assert not eng.running and eng.ticks > 0 and eng.crash is None
