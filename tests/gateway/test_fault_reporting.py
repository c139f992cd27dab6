"""Faults are always reported (issue 12 item 11).

With a firmware watchdog fault latched, killing the firmware emulator used to
produce no new fault message and the state kept saying ``rig_state: "active"``.
Now every new fault is sent and kept (``state.faults``) while the first stays
latched, and a lost link reads ``"disconnected"``.
"""

from __future__ import annotations

import asyncio
from pathlib import Path

from gateway.app import GatewayApp
from gateway.control.safety import MAX_FAULTS, Estimates, FaultCode, SafetyLimits, SafetySupervisor
from gateway.emulator.process import EmulatorProcess
from gateway.engine import TickEngine
from gateway.loop.scheduler import LoopMode
from gateway.rig.base import SAFE_COMMAND, SensorSample, StatusBits
from gateway.rig.sim.rig import SimRig
from tests.gateway.stream.test_ws_server import make_options, make_settings, open_reader, started

LIMITS = SafetyLimits(comms_timeout_s=0.01)
AT_REST = Estimates()


def sample(seq: int, status: StatusBits = StatusBits.NONE) -> SensorSample:
    return SensorSample(seq, seq * 1e-3, 0, 0, 0.0, status)


# ------------------------------------------------------------ supervisor (pure)
def test_a_fault_while_latched_is_appended_once_and_the_first_stays_latched() -> None:
    sup = SafetySupervisor(LIMITS, check_comms=True)
    wd = StatusBits.WATCHDOG_EXPIRED
    sup.check(0.000, AT_REST, sample(1, wd), SAFE_COMMAND)
    assert sup.fault is not None and sup.fault.reason == "firmware watchdog"
    for k in range(2, 10):  # the cause itself is not news, tick after tick
        sup.check(k * 1e-3, AT_REST, sample(k, wd), SAFE_COMMAND)
    assert len(sup.faults) == 1
    # The link goes: the same sample, no fresh frame for longer than the timeout.
    for k in range(10, 40):
        sup.check(k * 1e-3, AT_REST, sample(9, wd), SAFE_COMMAND)
    assert [f.code for f in sup.faults] == [FaultCode.FIRMWARE, FaultCode.COMMS]
    assert sup.fault is sup.faults[0]  # the cause stays latched
    # Frames again, then lost again: a new loss is a new fault.
    for k in range(40, 45):
        sup.check(k * 1e-3, AT_REST, sample(k, wd), SAFE_COMMAND)
    for k in range(45, 70):
        sup.check(k * 1e-3, AT_REST, sample(44, wd), SAFE_COMMAND)
    assert [f.code for f in sup.faults][-1] is FaultCode.COMMS and len(sup.faults) == 3


def test_estop_and_button_while_latched_are_reported_and_reset_clears_the_list() -> None:
    sup = SafetySupervisor(LIMITS)
    sup.trip(0.0, FaultCode.POSITION, "terminal 1 outside position limits")
    sup.estop("ui button")
    sup.check(0.001, AT_REST, sample(1), SAFE_COMMAND)
    sup.check(0.002, AT_REST, sample(2, StatusBits.ESTOP_BUTTON), SAFE_COMMAND)
    sup.check(0.003, AT_REST, sample(3, StatusBits.ESTOP_BUTTON), SAFE_COMMAND)
    assert [(f.code, f.reason) for f in sup.faults] == [
        (FaultCode.POSITION, "terminal 1 outside position limits"),
        (FaultCode.ESTOP, "e-stop (ui button)"),
        (FaultCode.ESTOP, "e-stop (hardware button)"),
    ]
    assert sup.fault is not None and sup.fault.code is FaultCode.POSITION
    assert sup.request_reset(0.004, AT_REST, sample(4))
    assert sup.fault is None and sup.faults == []


def test_the_list_is_bounded() -> None:
    sup = SafetySupervisor(LIMITS)
    sup.trip(0.0, FaultCode.POSITION, "first")
    for k in range(3 * MAX_FAULTS):
        sup.estop(f"press {k}")
        sup.check(k * 1e-3, AT_REST, sample(k), SAFE_COMMAND)
    assert len(sup.faults) == MAX_FAULTS and sup.faults[0].reason == "first"


def test_engine_sends_one_event_per_new_fault() -> None:
    engine = TickEngine(SimRig(), mode=LoopMode.FAST, freeze_gc=False)
    engine.open()
    engine.estop("keyboard")
    engine.run(max_ticks=5)
    engine.estop("button")
    engine.run(max_ticks=5)
    faults = [e.data for e in engine.events if e.kind == "fault"]
    assert [(f["reason"], f["while_latched"]) for f in faults] == [
        ("e-stop (keyboard)", False),
        ("e-stop (button)", True),
    ]


# ---------------------------------------------------------- real pty emulator
async def test_killed_emulator_under_a_latched_watchdog_fault_is_reported(
    tmp_path: Path,
) -> None:
    with EmulatorProcess(["--seed", "5"]) as emu:
        # Host comms limit generous (a busy VM must not trip it first); the
        # firmware watchdog keeps its 5 ms default.
        options = make_options(
            rig=f"serial:{emu.path}",
            loop_mode=LoopMode.DEVICE_CLOCKED,
            limits=SafetyLimits(comms_timeout_s=0.2),
        )
        gw = await started(GatewayApp(make_settings(tmp_path), options))
        try:
            r = await open_reader(gw)
            await r.wait_for(lambda m: m["type"] == "state" and m["rig_state"] == "active")
            # What a busy machine does at start-up (here it often happens by itself,
            # before we connect): no command for longer than the firmware watchdog.
            # Pause the tick thread (it leaves the rig safe) to be sure.
            await asyncio.to_thread(gw.engine.stop)
            await asyncio.sleep(0.1)
            gw.engine.start(realtime=False)
            latched = await r.wait_for(lambda m: m["type"] == "state" and m["fault"] is not None)
            assert latched["fault"]["reason"] == "firmware watchdog", latched["fault"]
            assert latched["faults"] == [latched["fault"]]
            mark = len(r.messages)

            emu.proc.kill()  # the firmware emulator dies: the pty hangs up
            later = await r.wait_for(lambda m: m["type"] == "fault", after=mark)
            assert later["code"] == "comms" and later["while_latched"] is True
            state = await r.wait_for(
                lambda m: (
                    m["type"] == "state"
                    and m["rig_state"] == "disconnected"
                    and len(m["faults"]) == 2
                ),
                after=mark,
            )
            assert state["fault"]["code"] == "firmware"  # the cause stays latched
            assert [f["code"] for f in state["faults"]] == ["firmware", "comms"]
            assert state["faults"][1]["detail"]  # the technical detail is kept
            # ...and goes to the backend with the heartbeat (kept as the rig's last status).
            beat = gw._heartbeat_state()
            assert beat["rig_state"] == "disconnected"
            assert [f["code"] for f in beat["detail"]["faults"]] == ["firmware", "comms"]
            await r.close()
        finally:
            await gw.stop()
