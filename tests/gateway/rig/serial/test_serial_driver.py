"""SerialRig over a real pty against the emulator subprocess (or a silent pty).

Timing: no assertion depends on how fast this VM is. Limits that are not the
subject of a test are generous (comms 200 ms, watchdog 100 ms) so a
descheduled process cannot trip them; assertions are on states and counters.
"""

from __future__ import annotations

import itertools
import math
import os
import time
from collections.abc import Iterator

import pytest

from gateway.control.safety import SafetyLimits
from gateway.emulator.process import EmulatorProcess
from gateway.rig.base import SAFE_COMMAND, Command, RigState
from gateway.rig.serial.driver import (
    HandshakeError,
    SerialPortError,
    SerialRig,
    SerialRigConfig,
    SerialRigError,
    firmware_limits,
)

COUPLED = Command(duty=0.0, bridge_enabled=True, relay_closed=True)
GENEROUS = SafetyLimits(comms_timeout_s=0.2)
CFG = SerialRigConfig(watchdog_s=0.1)


@pytest.fixture(scope="module")
def emulator() -> Iterator[EmulatorProcess]:
    with EmulatorProcess(["--seed", "1"]) as emu:
        yield emu


@pytest.fixture
def rig(emulator: EmulatorProcess) -> Iterator[SerialRig]:
    r = SerialRig(emulator.path, GENEROUS, CFG)
    r.configure()
    try:
        yield r
    finally:
        r.finalize()


# --------------------------------------------------------------- startup errors
def test_missing_port_is_a_one_line_startup_error(tmp_path: object) -> None:
    rig = SerialRig("/dev/duet-no-such-port")
    with pytest.raises(SerialPortError) as info:
        rig.configure()
    msg = str(info.value)
    assert "\n" not in msg and "/dev/duet-no-such-port" in msg and "does not exist" in msg
    assert isinstance(info.value, SerialRigError)
    assert rig.state is RigState.UNCONFIGURED


def test_busy_port_is_a_startup_error(rig: SerialRig, emulator: EmulatorProcess) -> None:
    second = SerialRig(emulator.path)
    with pytest.raises(SerialPortError, match="busy"):
        second.configure()


def test_regular_file_is_not_a_serial_port(tmp_path: os.PathLike[str]) -> None:
    path = os.path.join(os.fspath(tmp_path), "not-a-tty")
    with open(path, "wb"):
        pass
    with pytest.raises(SerialPortError) as info:
        SerialRig(path).configure()
    assert "\n" not in str(info.value)


def test_silent_port_times_out_the_handshake() -> None:
    master, slave = os.openpty()
    try:
        path = os.ttyname(slave)
        rig = SerialRig(path, config=SerialRigConfig(handshake_timeout_s=0.3))
        with pytest.raises(HandshakeError, match="no HELLO_ACK"):
            rig.configure()
        assert rig.state is RigState.UNCONFIGURED
    finally:
        os.close(slave)
        os.close(master)


def test_version_mismatch_names_both_versions() -> None:
    with EmulatorProcess(["--protocol-version", "9", "--firmware-id", "old-fw"]) as emu:
        with pytest.raises(HandshakeError) as info:
            SerialRig(emu.path).configure()
        msg = str(info.value)
        assert "old-fw" in msg and "v9" in msg and "v1" in msg


def test_unexpected_gear_ratios_are_refused(emulator: EmulatorProcess) -> None:
    cfg = SerialRigConfig(expect_gear_ratios=(43.0, 43.0))
    with pytest.raises(HandshakeError, match="gear ratios"):
        SerialRig(emulator.path, config=cfg).configure()


# --------------------------------------------------------------- streaming
def test_read_blocks_for_the_next_frame_and_seq_advances(rig: SerialRig) -> None:
    rig.activate()
    seqs = []
    for _ in range(50):
        s = rig.read()
        rig.write(SAFE_COMMAND)
        seqs.append(s.seq)
    assert all(b > a for a, b in itertools.pairwise(seqs))
    c = rig.link_counters()
    assert c["connected"] == 1 and c["frames"] >= 50
    assert c["crc_errors"] == c["framing_errors"] == 0
    assert rig.limits_loaded


def test_frames_stopping_gives_the_stale_sample_after_the_timeout(
    emulator: EmulatorProcess,
) -> None:
    rig = SerialRig(emulator.path, SafetyLimits(comms_timeout_s=0.02), CFG)
    rig.configure()
    try:
        rig.activate()
        first = rig.read()
        rig.write(SAFE_COMMAND)
        emulator.command("drop 5000")  # frames stop (until "clear")
        time.sleep(0.05)
        last = rig.read()  # whatever was already in flight
        rig.write(SAFE_COMMAND)
        stale = []
        for _ in range(5):
            t0 = time.monotonic()
            s = rig.read()
            stale.append((s.seq, time.monotonic() - t0))
            rig.write(SAFE_COMMAND)
        # the seq does not advance: that is what the supervisor reads as stale
        assert {seq for seq, _ in stale} == {last.seq} and last.seq >= first.seq
        # read() returns instead of blocking forever (loose bound: a noisy VM)
        assert all(dt < 0.3 for _, dt in stale)
        assert rig.link_counters()["stale_reads"] >= 5
        # one command per frame: after a stale read the same command is withheld
        assert rig.link_counters()["withheld_commands"] >= 4
    finally:
        rig.finalize()
        emulator.command("clear")


def _read_until_fresh(rig: SerialRig, attempts: int = 200) -> None:
    """Read until one read returns a fresh frame (the stale-read counter stays put)."""
    for _ in range(attempts):
        before = rig.link_counters()["stale_reads"]
        rig.read()
        if rig.link_counters()["stale_reads"] == before:
            return
    raise AssertionError(f"no fresh sensor frame in {attempts} reads")


def test_safer_command_goes_out_even_after_a_stale_read(emulator: EmulatorProcess) -> None:
    rig = SerialRig(emulator.path, SafetyLimits(comms_timeout_s=0.02), CFG)
    rig.configure()
    try:
        rig.activate()
        _read_until_fresh(rig)  # on a busy machine a 20 ms wait can miss the first frame
        assert rig.write(COUPLED).relay_closed
        emulator.command("drop 5000")
        time.sleep(0.05)
        rig.read()
        rig.read()  # stale
        sent = rig.link_counters()["commands_sent"]
        assert rig.write(COUPLED).relay_closed  # withheld: the last command stays in force
        assert rig.link_counters()["commands_sent"] == sent
        applied = rig.write(SAFE_COMMAND)
        assert not applied.relay_closed and rig.link_counters()["commands_sent"] == sent + 1
    finally:
        rig.finalize()
        emulator.command("clear")


def test_late_commands_are_counted(rig: SerialRig) -> None:
    rig.activate()
    for _ in range(10):
        rig.read()
        rig.write(SAFE_COMMAND)
    for _ in range(3):
        rig.read()
        time.sleep(0.01)  # answer 10 ms late: the firmware applies it periods later
        rig.write(SAFE_COMMAND)
    for _ in range(20):
        rig.read()
        rig.write(SAFE_COMMAND)
    assert rig.link_counters()["late_commands"] >= 1


def test_send_limits_at_session_start_is_acknowledged(
    rig: SerialRig, emulator: EmulatorProcess
) -> None:
    rig.activate()
    since = emulator.mark()
    subject = SafetyLimits.from_rom_deg(0.0, 100.0, comms_timeout_s=0.2)
    rig.send_limits(subject)
    assert not rig.limits_loaded
    for _ in range(200):
        rig.read()
        rig.write(SAFE_COMMAND)
        if rig.limits_loaded:
            break
    assert rig.limits_loaded
    want = firmware_limits(subject, (66.0, 66.0), CFG)
    ev = emulator.wait_event(
        lambda e: e.get("event") == "limits" and e["pos_max_1"] == want.pos_max_1, since=since
    )
    assert ev["loaded"] and ev["pos_min_2"] == want.pos_min_2
    # the firmware's own limits are wider than the host's (the host trips first)
    k = 2048 * 66 / (2 * math.pi)
    assert want.pos_max_1 > math.radians(100.0) * k and want.pos_min_1 < 0


def test_send_limits_rejects_unencodable_limits(rig: SerialRig) -> None:
    with pytest.raises(ValueError):
        rig.send_limits(SafetyLimits(current_max_a=100.0))  # > u16 mA on the wire


def test_deactivate_disarms_the_firmware_watchdog(
    rig: SerialRig, emulator: EmulatorProcess
) -> None:
    rig.activate()
    for _ in range(5):
        rig.read()
        rig.write(SAFE_COMMAND)
    assert emulator.status()["armed"]
    rig.deactivate()
    st = emulator.status()
    assert not st["armed"] and not st["limits_loaded"] and st["fault"] == "NONE"
    s1 = rig.read()
    assert rig.read().seq > s1.seq  # still streaming (inactive = monitoring)


# ----------------------------------------------- a rig that handshakes, then is silent
def test_rig_that_never_streams_trips_the_supervisors_comms_check() -> None:
    """Handshake and LIMITS are acknowledged, but no SENSOR frame ever comes:
    every read is the same stale sample and the supervisor latches ``comms``
    once ``comms_timeout_s`` has passed since its first tick (engine time is
    injected: nothing here depends on how fast the VM is)."""
    import select
    import threading

    from gateway.control.safety import Estimates, FaultCode, SafetySupervisor
    from gateway.rig.serial.codec import (
        Decoder,
        HelloAckFrame,
        HelloFrame,
        LimitsFrame,
        StatusFlags,
        StatusFrame,
        encode,
    )

    master, slave = os.openpty()
    stop = threading.Event()

    def mute_firmware() -> None:  # answers HELLO and LIMITS, never streams
        dec, seq = Decoder(), 0
        while not stop.is_set():
            if not select.select([master], [], [], 0.02)[0]:
                continue
            try:
                data = os.read(master, 4096)
            except OSError:
                return
            for f in dec.feed(data):
                seq += 1
                if isinstance(f, HelloFrame):
                    os.write(master, encode(HelloAckFrame(seq, 1, f.nonce, "mute", 66.0, 66.0)))
                elif isinstance(f, LimitsFrame):
                    flags = int(StatusFlags.HANDSHAKE_DONE | StatusFlags.LIMITS_LOADED)
                    os.write(master, encode(StatusFrame(seq, 0, 0, flags=flags, ack_seq=f.seq)))

    fw = threading.Thread(target=mute_firmware, daemon=True)
    fw.start()
    limits = SafetyLimits()  # the real 3 ms comms timeout
    cfg = SerialRigConfig(frame_timeout_s=0.002, handshake_timeout_s=10.0, limits_ack_timeout_s=5.0)
    rig = SerialRig(os.ttyname(slave), limits, cfg)
    sup = SafetySupervisor(limits, check_comms=True)
    try:
        rig.configure()
        rig.activate()
        assert rig.limits_loaded
        t0, seqs, tripped_at = 5.0, set(), None
        for k in range(6):  # ticks 1 ms apart in engine time
            s = rig.read()
            seqs.add(s.seq)
            rig.write(sup.check(t0 + k * 1e-3, Estimates(), s, SAFE_COMMAND))
            if sup.fault is not None and tripped_at is None:
                tripped_at = k
        assert len(seqs) == 1  # never a fresh frame
        assert rig.link_counters()["frames"] == 0 and rig.link_counters()["stale_reads"] == 6
        assert sup.fault is not None and sup.fault.code is FaultCode.COMMS
        assert tripped_at == 4  # 4 ms > 3 ms after the first tick; 3 ms was still allowed
    finally:
        stop.set()
        rig.finalize()
        fw.join(2.0)
        os.close(slave)
        os.close(master)
