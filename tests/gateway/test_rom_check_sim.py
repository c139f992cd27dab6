"""The range-of-motion check against the simulator, over the real websocket (issue 16).

The browser's ``limb_input`` moves the checked handle (the therapist's or the
subject's hand); the gateway tracks its extremes from the tick stream with the
mirroring loop open; capture gives them, a handle pushed past the rig's hard
limit latches the supervisor's position fault and ends the check.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from gateway.app import GatewayApp
from gateway.control.safety import SafetyLimits
from gateway.engine import DriveMode
from tests.gateway.stream.test_ws_server import (
    Reader,
    make_options,
    make_settings,
    open_reader,
    started,
    until,
)
from tests.gateway.test_app import short_demo


def rom(kind: str) -> Any:
    return lambda m: m["type"] == "rom_check" and m["status"] == kind


async def move(r: Reader, target: float, terminal: int, **kw: Any) -> None:
    key = f"theta_{terminal}"
    await r.send({"type": "limb_input", "position_deg": target, **kw})
    await r.wait_for(lambda m: m["type"] == "samples" and abs(m[key][-1] - target) < 2.0)


async def test_a_passive_check_of_each_handle_captures_its_extremes(tmp_path: Path) -> None:
    gw = await started(GatewayApp(make_settings(tmp_path), make_options(interactive=True)))
    try:
        r = await open_reader(gw)
        mark = start = await r.send(
            {"type": "rom_check_start", "side": "left", "method": "passive"}
        )
        first = await r.wait_for(rom("running"), after=mark)
        assert (first["side"], first["method"]) == ("left", "passive")
        # The rig's hard limits (settings ∩ firmware) are what the check runs inside.
        assert (first["limit_min_deg"], first["limit_max_deg"]) == (-30.0, 150.0)
        assert gw.engine.drive_mode is DriveMode.FREE  # the mirroring loop open
        for target in (30.0, 70.0, 2.0, 40.0):
            await move(r, target, 1)
        live = await r.wait_for(
            lambda m: m["type"] == "rom_check" and (m["max_deg"] or 0) > 68.0, after=mark
        )
        assert live["status"] == "running" and live["min_deg"] < 4.0
        assert live["angle_deg"] is not None
        # No protocol and no second check while it runs.
        mark = await r.send({"type": "start_protocol", "spec": short_demo()})
        err = await r.wait_for(lambda m: m["type"] == "error", after=mark)
        assert err["command"] == "start_protocol" and "range-of-motion check" in err["message"]
        mark = await r.send({"type": "rom_check_start", "side": "right", "method": "active"})
        err = await r.wait_for(lambda m: m["type"] == "error", after=mark)
        assert "already running" in err["message"]
        mark = await r.send({"type": "rom_check_capture"})
        done = await r.wait_for(rom("captured"), after=mark)
        assert 68.0 < done["max_deg"] <= 71.0 and -2.0 <= done["min_deg"] < 4.0
        assert gw.engine.fault is None and not gw.rom.running
        # The loop was open: the other handle was not driven along (it rests where it was).
        during = [x for m in r.messages[start:] if m["type"] == "samples" for x in m["theta_2"]]
        assert during and max(during) - min(during) < 10.0

        # The right handle: limb_input moves terminal 2 for the check's length.
        mark = await r.send({"type": "rom_check_start", "side": "right", "method": "active"})
        await r.wait_for(rom("running"), after=mark)
        await until(lambda: gw.active_side() == 2)
        await move(r, 50.0, 2, side=2)
        await move(r, 10.0, 2, side=2)
        mark = await r.send({"type": "rom_check_capture"})
        done = await r.wait_for(rom("captured"), after=mark)
        assert done["side"] == "right" and done["method"] == "active"
        assert 48.0 < done["max_deg"] <= 51.0 and done["min_deg"] < 12.0
        assert gw.active_side() == 1  # back to the direction's active side
        await r.close()
    finally:
        await gw.stop()


async def test_bad_input_is_refused_naming_the_field(tmp_path: Path) -> None:
    gw = await started(GatewayApp(make_settings(tmp_path), make_options(interactive=True)))
    try:
        r = await open_reader(gw)
        mark = await r.send({"type": "rom_check_start", "side": "middle", "method": "passive"})
        err = await r.wait_for(lambda m: m["type"] == "error", after=mark)
        assert (err["field"], err["command"]) == ("side", "rom_check_start")
        mark = await r.send({"type": "rom_check_start", "side": "left", "method": "guess"})
        err = await r.wait_for(lambda m: m["type"] == "error", after=mark)
        assert err["field"] == "method"
        mark = await r.send({"type": "rom_check_capture"})
        err = await r.wait_for(lambda m: m["type"] == "error", after=mark)
        assert "no range-of-motion check is running" in err["message"]
        # Less than 5°: refused naming the range; the check goes on, nothing captured.
        mark = await r.send({"type": "rom_check_start", "side": "left", "method": "active"})
        await r.wait_for(rom("running"), after=mark)
        await move(r, 3.0, 1)
        mark = await r.send({"type": "rom_check_capture"})
        err = await r.wait_for(lambda m: m["type"] == "error", after=mark)
        assert err["field"] == "range_deg" and "less than the 5°" in err["message"]
        assert gw.rom.running and r.of("rom_check")[-1]["status"] != "captured"
        mark = await r.send({"type": "rom_check_cancel"})
        await r.wait_for(rom("cancelled"), after=mark)
        # While a protocol runs a check is refused, with the reason.
        mark = await r.send({"type": "start_protocol", "spec": short_demo()})
        await r.wait_for(lambda m: m["type"] == "event" and m["event"] == "protocol_start")
        mark = await r.send({"type": "rom_check_start", "side": "left", "method": "passive"})
        err = await r.wait_for(lambda m: m["type"] == "error", after=mark)
        assert err["command"] == "rom_check_start" and "a protocol is running" in err["message"]
        assert not gw.rom.running
        await r.send({"type": "stop"})
        await until(lambda: not gw.sessions.busy)
        await r.close()
    finally:
        await gw.stop()


async def test_pushing_past_the_hard_limit_latches_the_position_fault(tmp_path: Path) -> None:
    # A rig whose hard limits are narrower than the simulated arm can move.
    opts = make_options(interactive=True, limits=SafetyLimits.from_rom_deg(-20.0, 45.0))
    gw = await started(GatewayApp(make_settings(tmp_path), opts))
    try:
        r = await open_reader(gw)
        mark = await r.send({"type": "rom_check_start", "side": "left", "method": "passive"})
        first = await r.wait_for(rom("running"), after=mark)
        assert first["limit_max_deg"] == 45.0
        await r.send({"type": "limb_input", "position_deg": 90.0})
        fault = await r.wait_for(lambda m: m["type"] == "fault", after=mark)
        assert fault["code"] == "position" and "terminal 1" in fault["reason"]
        ended = await r.wait_for(rom("faulted"), after=mark)
        assert ended["fault_code"] == "position"
        assert "position fault" in ended["message"] and "nothing was captured" in ended["message"]
        # Nothing tracked past the limit, and nothing to capture.
        assert ended["max_deg"] is not None and ended["max_deg"] <= 46.0
        assert gw.engine.fault is not None and not gw.rom.running
        mark = await r.send({"type": "rom_check_capture"})
        err = await r.wait_for(lambda m: m["type"] == "error", after=mark)
        assert err["command"] == "rom_check_capture"
        # While the fault is latched no new check starts.
        mark = await r.send({"type": "rom_check_start", "side": "left", "method": "passive"})
        err = await r.wait_for(lambda m: m["type"] == "error", after=mark)
        assert "fault is latched" in err["message"]
        await r.close()
    finally:
        await gw.stop()
