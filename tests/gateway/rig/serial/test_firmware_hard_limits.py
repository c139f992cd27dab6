"""The firmware's own hard limits (HARD_LIMITS at the handshake) bound the envelope.

Codec and emulator with byte strings; driver and gateway over a real pty
against the emulator subprocess (``--hard-limits-deg``). Timing: generous
comms and watchdog limits, assertions on states and events only.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

import pytest

from gateway.app import GatewayApp
from gateway.control.safety import SafetyLimits
from gateway.emulator.process import EmulatorProcess
from gateway.loop.scheduler import LoopMode
from gateway.rig.base import COUNTS_PER_MOTOR_REV
from gateway.rig.serial.codec import (
    Decoder,
    FirmwareFault,
    HardLimitsFrame,
    HelloAckFrame,
    encode,
)
from gateway.rig.serial.driver import SerialRig, SerialRigConfig, firmware_limits
from gateway.session.sync import Assignment
from tests.gateway.emulator.test_emulator import Host, make_fw, of
from tests.gateway.stream.test_ws_server import make_options, make_settings, started
from tests.support.waiting import eventually
from training.envelope import Envelope

K = COUNTS_PER_MOTOR_REV * 66.0 / (2 * math.pi)  # counts per handle radian at 66:1
HARD = (math.ceil(math.radians(-10.0) * K), math.floor(math.radians(120.0) * K))
GENEROUS = SafetyLimits(comms_timeout_s=0.2)
CFG = SerialRigConfig(watchdog_s=0.1)


def test_hard_limits_frame_round_trips() -> None:
    f = HardLimitsFrame(7, 0xDEADBEEF, -1, 2, -3, 4)
    assert Decoder().feed(encode(f)) == [f]


def test_the_firmware_reports_its_hard_limits_before_the_ack_and_enforces_them() -> None:
    fw = make_fw(hard_limits_counts=(HARD[0], HARD[1], HARD[0], HARD[1]))
    host = Host(fw)
    out = host.hello()
    kinds = [type(f) for f in out]
    assert kinds.index(HardLimitsFrame) < kinds.index(HelloAckFrame)
    (hard,) = of(out, HardLimitsFrame)
    assert hard.nonce == 0xABCD and (hard.pos_min_1, hard.pos_max_1) == HARD
    # The default host limits (−30…150° + 2°) lie beyond 120°: refused.
    host.limits()
    assert fw.fault == FirmwareFault.BAD_LIMITS and fw.limits is None
    # Capped at the hard limits, the same limits are accepted.
    host.hello()
    capped = firmware_limits(
        SafetyLimits(),
        (66.0, 66.0),
        hard_limits=Envelope(HARD[0] / K, HARD[1] / K, HARD[0] / K, HARD[1] / K),
    )
    host.limits(capped)
    assert fw.fault == FirmwareFault.NONE and fw.limits is not None


def test_firmware_without_hard_limits_sends_none() -> None:
    assert of(Host(make_fw()).hello(), HardLimitsFrame) == []


@pytest.fixture(scope="module")
def emulator() -> Iterator[EmulatorProcess]:
    with EmulatorProcess(["--seed", "3", "--hard-limits-deg=-10,120"]) as emu:
        yield emu


async def test_the_gateway_never_sends_limits_beyond_the_firmwares(
    emulator: EmulatorProcess, tmp_path: Path
) -> None:
    rig = SerialRig(emulator.path, GENEROUS, CFG)
    rig.configure()
    assert rig.hard_limits is not None
    assert rig.hard_limits.within(Envelope.symmetric_deg(-10.0, 120.0), 1e-12)
    since = emulator.mark()
    gw = await started(
        GatewayApp(
            make_settings(tmp_path),
            make_options(
                loop_mode=LoopMode.DEVICE_CLOCKED,
                realtime=True,
                limits=GENEROUS,
                stream_process=False,
            ),
            rig=rig,
        )
    )
    try:
        # The rig's envelope is settings (−30…150°) ∩ the firmware's (−10…120°).
        assert gw.hard_envelope == rig.hard_limits
        first = emulator.wait_event(lambda e: e.get("event") == "limits", since=since)
        assert first["loaded"], first
        assert first["pos_max_1"] <= HARD[1] and first["pos_min_2"] >= HARD[0]
        # A session record of −180…180° cannot move the backstop past the hard stops.
        since = emulator.mark()
        wide = {
            "theta_1_min_deg": -180.0,
            "theta_1_max_deg": 180.0,
            "theta_2_min_deg": -180.0,
            "theta_2_max_deg": 180.0,
        }
        gw.sessions.apply_limits(gw.sessions.session_limits(Assignment("s", {}, wide)))
        ev = emulator.wait_event(lambda e: e.get("event") == "limits", since=since)
        assert ev["loaded"], ev
        assert (ev["pos_min_1"], ev["pos_max_1"]) == HARD
        eventually(lambda: rig.limits_loaded, "the LIMITS acknowledgement")
        # The host supervisor's own envelope is the firmware's (less its margin, none left).
        eventually(
            lambda: math.isclose(gw.engine.supervisor.limits.theta_1_max_rad, HARD[1] / K),
            "the session limits on the host",
        )
        assert gw.engine.fault is None, gw.engine.fault
    finally:
        await gw.stop()
