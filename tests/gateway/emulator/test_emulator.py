"""Firmware emulator: the sans-I/O firmware (byte strings in, frames out) and the
``python -m gateway.emulator --pty`` process.

The firmware tests step it by hand, so watchdog timing is exact and uses no
wall clock (DESIGN §4: timing logic with an injected clock).
"""

from __future__ import annotations

import math
import os
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gateway.control.safety import SafetyLimits
from gateway.emulator import FaultInjector, Firmware
from gateway.emulator.process import EmulatorProcess
from gateway.rig.base import Command, StatusBits
from gateway.rig.serial.codec import (
    PROTOCOL_VERSION,
    CommandFlags,
    CommandFrame,
    Decoder,
    FirmwareFault,
    Frame,
    HelloAckFrame,
    HelloFrame,
    LimitsFrame,
    SensorFrame,
    StatusFlags,
    StatusFrame,
    encode,
)
from gateway.rig.serial.driver import firmware_limits
from gateway.rig.sim import PhysicsState, RigParams, SimRig

RELAY_BRIDGE = Command(duty=0.0, bridge_enabled=True, relay_closed=True)


class Host:
    """A scripted host: one sequence counter for all its frames, like the driver."""

    def __init__(self, fw: Firmware) -> None:
        self.fw = fw
        self.seq = 100
        self.t = 0.0
        self.last_sensor = 0

    def frame(self, f: Frame) -> bytes:
        return encode(f)

    def next_seq(self) -> int:
        self.seq += 1
        return self.seq

    def step(self, rx: bytes = b"") -> list[Frame]:
        self.t += 1e-3
        out = self.fw.step(rx, self.t)
        for f in out:
            if isinstance(f, SensorFrame):
                self.last_sensor = f.seq
        return out

    def hello(self, version: int = PROTOCOL_VERSION) -> list[Frame]:
        return self.step(encode(HelloFrame(self.next_seq(), version, 0xABCD)))

    def limits(self, frame: LimitsFrame | None = None) -> list[Frame]:
        if frame is None:
            frame = firmware_limits(SafetyLimits(), (66.0, 66.0))
        return self.step(encode(frame._replace(seq=self.next_seq())))

    def command(self, cmd: Command, **kw: int) -> bytes:
        f = CommandFrame.from_command(cmd, self.next_seq(), self.last_sensor)
        if kw:
            f = f._replace(**kw)
        return encode(f)

    def session(self) -> None:
        """HELLO, LIMITS, then one command closing relay and bridge."""
        self.hello()
        self.limits()
        self.step(self.command(RELAY_BRIDGE))
        self.step(self.command(RELAY_BRIDGE))


def make_fw(**kw: object) -> Firmware:
    return Firmware(SimRig(RigParams().without_limbs(), None), **kw)  # type: ignore[arg-type]


def fault_of(fw: Firmware) -> FirmwareFault:
    """The latched fault, read afresh (a call, so type checkers don't narrow it)."""
    return fw.fault


def of(frames: list[Frame], kind: type) -> list:  # type: ignore[type-arg]
    return [f for f in frames if type(f) is kind]


# --------------------------------------------------------------- handshake
def test_no_sensor_frames_before_hello_then_ack_status_and_stream() -> None:
    fw = make_fw()
    host = Host(fw)
    assert host.step() == []
    out = host.hello()
    (ack,) = of(out, HelloAckFrame)
    assert ack.nonce == 0xABCD and ack.accepted and ack.protocol_version == PROTOCOL_VERSION
    assert (ack.gear_ratio_1, ack.gear_ratio_2) == (66.0, 66.0)
    (st,) = of(out, StatusFrame)
    assert st.flags & StatusFlags.HANDSHAKE_DONE and st.ack_seq == host.seq
    seqs = []
    for _ in range(5):
        (s,) = of(host.step(), SensorFrame)
        seqs.append(s.seq)
    # one counter for all the rig's frames: ack, status, then sensors
    assert seqs == [2, 3, 4, 5, 6]
    assert fw.snapshot()["fault"] == "NONE"


def test_version_mismatch_is_refused_and_silent() -> None:
    fw = make_fw()
    host = Host(fw)
    out = host.hello(version=PROTOCOL_VERSION + 1)
    (ack,) = of(out, HelloAckFrame)
    assert not ack.accepted
    (st,) = of(out, StatusFrame)
    assert st.fault == FirmwareFault.VERSION_MISMATCH
    assert not any(of(host.step(), SensorFrame) for _ in range(5))


def test_limits_ack_and_bad_limits() -> None:
    fw = make_fw()
    host = Host(fw)
    host.hello()
    out = host.limits()
    (st,) = of(out, StatusFrame)
    assert st.ack_seq == host.seq and st.flags & StatusFlags.LIMITS_LOADED
    bad = firmware_limits(SafetyLimits(), (66.0, 66.0))._replace(pos_min_1=10, pos_max_1=10)
    out = host.limits(bad)
    st = of(out, StatusFrame)[-1]
    assert st.fault == FirmwareFault.BAD_LIMITS and not st.flags & StatusFlags.LIMITS_LOADED


# --------------------------------------------------------------- watchdog
@pytest.mark.parametrize("watchdog_ms", [5, 12])
def test_watchdog_trips_after_exactly_watchdog_ms_without_a_command(watchdog_ms: int) -> None:
    fw = make_fw()
    host = Host(fw)
    host.hello()
    host.limits(firmware_limits(SafetyLimits(), (66.0, 66.0))._replace(watchdog_ms=watchdog_ms))
    host.step(host.command(RELAY_BRIDGE))
    assert fw.armed and fw.applied.relay_closed and fw.applied.bridge_enabled
    last_cmd_tick = fw.ticks
    trip_tick = None
    for _ in range(3 * watchdog_ms):
        host.step()
        if fw.fault != FirmwareFault.NONE:
            trip_tick = fw.ticks
            break
    assert trip_tick == last_cmd_tick + watchdog_ms
    assert fw.fault == FirmwareFault.WATCHDOG
    # relay open and bridge off in the same period
    assert not fw.applied.relay_closed and not fw.applied.bridge_enabled
    (ev,) = [e for e in fw.events if e["event"] == "fault"]
    assert ev["fault"] == "WATCHDOG" and ev["ms_since_last_command"] == watchdog_ms
    assert ev["relay_closed_before"] is True
    (s,) = of(host.step(), SensorFrame)
    assert s.status & StatusBits.FIRMWARE_FAULT and s.status & StatusBits.WATCHDOG_EXPIRED
    assert not s.status & (StatusBits.RELAY_CLOSED | StatusBits.BRIDGE_ENABLED)


def test_watchdog_not_armed_before_limits_and_first_command() -> None:
    fw = make_fw()
    host = Host(fw)
    host.hello()
    for _ in range(20):
        host.step()
    host.limits()
    for _ in range(20):
        host.step()
    assert fw.fault == FirmwareFault.NONE and not fw.armed


def test_invalid_commands_do_not_feed_the_watchdog() -> None:
    fw = make_fw()
    host = Host(fw)
    host.session()
    stale = host.command(RELAY_BRIDGE)
    host.step(stale)
    for k in range(10):
        # a duplicate, a reserved flag bit, a corrupted CRC: none is valid
        junk = [stale, host.command(RELAY_BRIDGE, flags=0x80 | int(CommandFlags.RELAY_CLOSE))]
        bad = bytearray(host.command(RELAY_BRIDGE))
        bad[3] ^= 0x10
        junk.append(bytes(bad))
        host.step(junk[k % 3])
        if fw.fault != FirmwareFault.NONE:
            break
    assert fw.fault == FirmwareFault.WATCHDOG
    snap = fw.snapshot()
    assert snap["bad_flags"] >= 1 and snap["rx_crc_errors"] + snap["rx_framing_errors"] >= 1


def test_latch_holds_until_clear_fault_with_outputs_off() -> None:
    fw = make_fw()
    host = Host(fw)
    host.session()
    for _ in range(10):
        host.step()
    assert fw.fault == FirmwareFault.WATCHDOG
    # commands asking for outputs keep the watchdog fed but apply nothing
    for _ in range(5):
        host.step(host.command(RELAY_BRIDGE))
        assert not fw.applied.relay_closed and not fw.applied.bridge_enabled
    # clear_fault with outputs on is refused
    host.step(host.command(Command(0.0, True, True, clear_fault=True)))
    assert fw.fault == FirmwareFault.WATCHDOG
    out = host.step(host.command(Command(clear_fault=True)))
    assert fault_of(fw) == FirmwareFault.NONE
    assert any(isinstance(f, StatusFrame) and f.fault == 0 for f in out)
    host.step(host.command(RELAY_BRIDGE))
    assert fw.applied.relay_closed
    snap = fw.snapshot()
    assert snap["unsafe_requests_while_latched"] == 6
    assert snap["outputs_on_while_latched"] == 0


def test_outputs_before_limits_latch_no_limits() -> None:
    fw = make_fw()
    host = Host(fw)
    host.hello()
    host.step(host.command(RELAY_BRIDGE))
    assert fw.fault == FirmwareFault.NO_LIMITS
    assert not fw.applied.relay_closed


def test_hello_clears_the_latch_and_forgets_the_limits() -> None:
    fw = make_fw()
    host = Host(fw)
    host.session()
    for _ in range(10):
        host.step()
    assert fw.fault == FirmwareFault.WATCHDOG
    host.hello()
    assert fault_of(fw) == FirmwareFault.NONE and fw.limits is None and not fw.armed


# --------------------------------------------------------------- own limits
def test_position_limit_trips_independently_of_the_host() -> None:
    fw = make_fw()
    host = Host(fw)
    host.session()
    beyond = math.radians(150.0 + 5.0)
    fw.rig.physics.set_state(PhysicsState(theta_1_rad=beyond, theta_2_rad=beyond))
    host.step(host.command(RELAY_BRIDGE))
    host.step(host.command(RELAY_BRIDGE))
    assert fw.fault == FirmwareFault.POSITION_LIMIT_1
    assert fw.fault_detail > fw.limits.pos_max_1  # type: ignore[union-attr]
    assert not fw.applied.relay_closed
    # the cause persists: clear_fault is answered but the latch stays
    host.step(host.command(Command(clear_fault=True)))
    assert fw.fault == FirmwareFault.POSITION_LIMIT_1


def test_current_limit_from_the_limits_frame() -> None:
    fw = make_fw()
    host = Host(fw)
    host.hello()
    lim = firmware_limits(SafetyLimits(), (66.0, 66.0))._replace(current_limit_ma=100)
    host.limits(lim)
    fw.rig.physics.i = 0.5  # 500 mA, above the firmware's 100 mA
    host.step(host.command(RELAY_BRIDGE))
    assert fw.fault == FirmwareFault.OVERCURRENT
    assert abs(fw.fault_detail) > 100


def test_late_commands_are_counted_by_the_firmware() -> None:
    fw = make_fw()
    host = Host(fw)
    host.session()
    old = host.last_sensor
    host.step()
    host.step()
    host.step(encode(CommandFrame.from_command(RELAY_BRIDGE, host.next_seq(), old)))
    assert fw.late_commands == 1


# --------------------------------------------------------------- injector
def test_fault_injector_drop_flip_garbage_are_all_counted() -> None:
    fw = make_fw()
    host = Host(fw)
    host.hello()
    inj = FaultInjector(seed=3)
    dec = Decoder()
    sensors = 0
    for k in range(300):
        if k % 30 == 10:
            inj.drop(1)
        elif k % 30 == 20:
            inj.flip(1)
        elif k % 30 == 25:
            inj.garbage(48)
        for f in dec.feed(inj.tx(host.step())):
            sensors += isinstance(f, SensorFrame)
    st = inj.stats()
    assert st["dropped_frames"] == 10 and st["flipped_frames"] == 10 and st["garbage_bursts"] == 10
    # every flip and every burst costs at least one rejected block
    assert dec.errors >= 20
    assert sensors <= 300 - 10 - 10


# --------------------------------------------------------------- the process
def test_process_prints_a_tty_path_first_and_serves_a_handshake() -> None:
    from gateway.rig.serial.driver import SerialRig

    with EmulatorProcess(["--gear-ratios", "43,66", "--torque-channels", "--seed", "7"]) as emu:
        assert emu.path.startswith("/dev/")
        assert stat.S_ISCHR(os.stat(emu.path).st_mode)
        rig = SerialRig(emu.path)
        rig.configure()
        try:
            assert rig.gear_ratios == (43.0, 66.0)
            assert rig.firmware is not None and rig.firmware.torque_channels == 3
            s = rig.read()
            assert s.status & StatusBits.TORQUE_CHANNELS and s.torque_1_nm is not None
            st = emu.status()
            assert st["handshake_done"] and st["fault"] == "NONE"
        finally:
            rig.finalize()
        emu.send("quit")
        assert emu.wait_event("exit")["event"] == "exit"


def test_cli_rejects_bad_gear_ratios() -> None:
    r = subprocess.run(
        [sys.executable, "-m", "gateway.emulator", "--pty", "--gear-ratios", "66"],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 2 and "N1,N2" in r.stderr


def test_hardware_estop_latches_and_clears_only_once_released() -> None:
    fw = make_fw()
    host = Host(fw)
    host.session()
    fw.set_estop(True)
    (s,) = of(host.step(host.command(RELAY_BRIDGE)), SensorFrame)
    assert fw.fault == FirmwareFault.ESTOP_BUTTON and s.status & StatusBits.ESTOP_BUTTON
    assert not fw.applied.relay_closed
    host.step(host.command(Command(clear_fault=True)))
    assert fw.fault == FirmwareFault.ESTOP_BUTTON  # still pressed
    fw.set_estop(False)
    host.step(host.command(Command(clear_fault=True)))
    assert fault_of(fw) == FirmwareFault.NONE


def test_periodic_fault_flags_inject_on_the_wire(tmp_path: Path) -> None:
    from gateway.rig.serial.driver import SerialRig, SerialRigConfig

    link = str(tmp_path / "rig")
    args = ["--drop-every-ms", "20", "--flip-every-ms", "30", "--garbage-every-ms", "45",
            "--unplug-after-ms", "600", "--replug-after-ms", "100"]  # fmt: skip
    with EmulatorProcess(args, link=link) as emu:
        assert emu.path == link
        cfg = SerialRigConfig(watchdog_s=0.1, backoff_initial_s=0.02, backoff_max_s=0.1)
        rig = SerialRig(link, SafetyLimits(comms_timeout_s=0.2), cfg)
        rig.configure()
        try:
            rig.activate()
            deadline = time.monotonic() + 10.0
            while rig.link_counters()["reconnects"] < 1 and time.monotonic() < deadline:
                rig.read()
                rig.write(Command())
            c = rig.link_counters()
            assert c["lost_frames"] > 0 and c["crc_errors"] + c["framing_errors"] > 0
            assert c["disconnects"] >= 1 and c["reconnects"] >= 1  # unplugged, replugged
            assert emu.wait_event("unplugged") and emu.wait_event("plugged")["path"] == link
        finally:
            rig.finalize()


# ------------------------------------------------------- real-time by default
# The emulator stands in for an MCU: time-shared, it sat on the run queue for
# 4-30 ms while the gateway started up, its stream really stopped and the
# gateway (rightly) latched comms loss. So the CLI puts its loop under
# SCHED_FIFO unless told not to. These tests check the request, not timing.
def test_cli_is_realtime_by_default_and_can_opt_out() -> None:
    from gateway.emulator.__main__ import build_parser

    p = build_parser()
    assert p.parse_args(["--pty"]).realtime is True
    assert p.parse_args(["--pty", "--realtime"]).realtime is True
    assert p.parse_args(["--pty", "--no-realtime"]).realtime is False


@pytest.mark.parametrize("fifo", [True, False])
def test_main_puts_the_loop_thread_under_sched_fifo_before_it_runs(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], fifo: bool
) -> None:
    import threading

    import gateway.loop.rt as rt
    from gateway.emulator import __main__ as cli
    from gateway.emulator.shell import Emulator

    calls: list[tuple[str, int]] = []

    def fake_try_realtime(priority: int = 50, cpu: int | None = None) -> rt.RealtimeStatus:
        calls.append(("realtime", threading.get_ident()))
        return rt.RealtimeStatus(fifo=fifo, priority=priority if fifo else 0, cpus=None,
                                 message="fake")  # fmt: skip

    def fake_run(self: Emulator, max_ticks: int | None = None) -> None:
        calls.append(("run", threading.get_ident()))

    monkeypatch.setattr(rt, "try_realtime", fake_try_realtime)
    monkeypatch.setattr(Emulator, "run", fake_run)
    assert cli.main(["--pty"]) == 0
    (rt_call, run_call) = calls  # requested once, before the loop, in the loop's thread
    assert rt_call[0] == "realtime" and run_call[0] == "run" and rt_call[1] == run_call[1]
    out, err = capsys.readouterr()
    events = [line for line in out.splitlines()[1:] if '"realtime"' in line]
    assert len(events) == 1 and f'"fifo": {str(fifo).lower()}' in events[0]
    assert ("comms loss" in err) is not fifo  # warn when the stream is not real-time


def test_main_with_no_realtime_stays_time_shared(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import gateway.loop.rt as rt
    from gateway.emulator import __main__ as cli
    from gateway.emulator.shell import Emulator

    def refuse(*a: object, **k: object) -> rt.RealtimeStatus:
        raise AssertionError("--no-realtime must not ask for SCHED_FIFO")

    monkeypatch.setattr(rt, "try_realtime", refuse)
    monkeypatch.setattr(Emulator, "run", lambda self, max_ticks=None: None)
    assert cli.main(["--pty", "--no-realtime"]) == 0
    assert '"realtime"' not in capsys.readouterr().out


@pytest.mark.parametrize(("realtime", "flag"), [(True, "--realtime"), (False, "--no-realtime")])
def test_emulator_process_passes_its_realtime_choice_explicitly(
    monkeypatch: pytest.MonkeyPatch, realtime: bool, flag: str
) -> None:
    import io

    import gateway.emulator.process as process

    class FakePopen:
        def __init__(self, cmd: list[str], **kw: object) -> None:
            self.cmd = cmd
            self.stdin = io.StringIO()
            self.stdout = io.StringIO("/dev/pts/fake\n")
            self.returncode = 0

        def poll(self) -> int:
            return 0

    monkeypatch.setattr(process.subprocess, "Popen", FakePopen)
    emu = process.EmulatorProcess(realtime=realtime)
    emu.close()
    assert flag in emu.cmd and ("--realtime" in emu.cmd) is realtime
