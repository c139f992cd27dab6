"""The range-of-motion check against the firmware emulator over a real pty (issue 16 item 1).

The gateway runs a :class:`SerialRig` on the emulator's pty, device-clocked as on
the real rig; a hand on the handle is the emulator's ``hand SIDE DEG`` control
command (a therapist's hand moving it there at 10 °/s). Pushed past the
firmware's hard limit (−10…120° here) a position fault latches and the check
ends ``faulted``. A capture goes up and back down (the emulator's hand speeds up
and slows down like a person's: its earlier reversal in one tick tripped the
firmware's acceleration limit on the bare handle).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from gateway.app import GatewayApp
from gateway.control.safety import SafetyLimits
from gateway.emulator.process import EmulatorProcess
from gateway.loop.scheduler import LoopMode
from gateway.rig.serial.driver import SerialRig, SerialRigConfig
from tests.gateway.stream.test_ws_server import (
    make_options,
    make_settings,
    open_reader,
    started,
)

# Generous timing: the shared CI machine can stall the host for tens of ms (SPEC §3).
# The plain position limit (no coasting-stop prediction): on a loaded host a frame
# the gateway missed makes one velocity estimate jump, which the prediction reads
# as a flung handle; this test is about the check, not that estimate.
GENEROUS = SafetyLimits(comms_timeout_s=0.2, stop_decel_rad_s2=0.0)
CFG = SerialRigConfig(watchdog_s=0.1)  # the most the firmware allows


def rom(kind: str) -> Any:
    return lambda m: m["type"] == "rom_check" and m["status"] == kind


@pytest.fixture
def emulator() -> Iterator[EmulatorProcess]:
    with EmulatorProcess(["--seed", "5", "--hard-limits-deg=-10,120"]) as emu:
        yield emu


async def serial_gateway(emulator: EmulatorProcess, tmp_path: Path) -> GatewayApp:
    rig = SerialRig(emulator.path, GENEROUS, CFG)
    rig.configure()
    opts = make_options(
        loop_mode=LoopMode.DEVICE_CLOCKED, realtime=True, limits=GENEROUS, stream_process=False
    )
    return await started(GatewayApp(make_settings(tmp_path), opts, rig=rig))


async def test_pushing_past_the_hard_limit_latches_the_position_fault(
    emulator: EmulatorProcess, tmp_path: Path
) -> None:
    gw = await serial_gateway(emulator, tmp_path)
    try:
        r = await open_reader(gw)
        mark = await r.send({"type": "rom_check_start", "side": "left", "method": "active"})
        await r.wait_for(rom("running"), after=mark)
        emulator.command("hand 1 130")  # 10° past the firmware's hard limit
        fault = await r.wait_for(lambda m: m["type"] == "fault", after=mark)
        # The host's limit is the firmware's (no margin left at its hard stop): whichever
        # trips first, the host's position fault or the firmware's backstop, latches.
        assert fault["code"] in ("position", "firmware"), fault
        ended = await r.wait_for(rom("faulted"), after=mark)
        assert ended["fault_code"] == fault["code"] and "nothing was captured" in ended["message"]
        assert ended["max_deg"] <= 121.0  # nothing counted past the trip
        assert gw.engine.fault is not None and not gw.rom.running
        await r.close()
    finally:
        emulator.command("hand 1 off")
        await gw.stop()


async def test_a_check_over_the_pty_captures_the_extremes_the_hand_reached(
    emulator: EmulatorProcess, tmp_path: Path
) -> None:
    gw = await serial_gateway(emulator, tmp_path)
    try:
        r = await open_reader(gw)
        mark = await r.send({"type": "rom_check_start", "side": "left", "method": "passive"})
        await r.wait_for(rom("running"), after=mark)
        # The therapist's hand takes the left handle up to 60°, then down to 20°.
        emulator.command("hand 1 60")
        await r.wait_for(lambda m: rom("running")(m) and (m["max_deg"] or 0) > 58.0, after=mark)
        emulator.command("hand 1 20")
        await r.wait_for(
            lambda m: rom("running")(m) and m["angle_deg"] is not None and m["angle_deg"] < 22.0,
            after=mark,
        )
        mark = await r.send({"type": "rom_check_capture"})
        done = await r.wait_for(rom("captured"), after=mark)
        assert done["side"] == "left" and done["method"] == "passive"
        # The start angle (0°, the emulator's rest) is the low end; the hand's 60° the top;
        # the way back down to 20° moved neither.
        assert 58.0 < done["max_deg"] <= 62.0, done
        assert -1.0 < done["min_deg"] < 1.0, done
        assert gw.engine.fault is None and not gw.rom.running
        await r.close()
    finally:
        emulator.command("hand 1 off")
        await gw.stop()
