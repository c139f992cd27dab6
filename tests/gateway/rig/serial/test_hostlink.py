"""The serial host link's exchanges without a port (gateway/rig/serial/hostlink.py):
byte strings to the sans-I/O firmware emulator and its answer, encoded, back
through a Decoder, as the driver sees them on the wire."""

from __future__ import annotations

import pytest

from gateway.control.safety import SafetyLimits
from gateway.emulator import Firmware
from gateway.rig.serial.codec import (
    PROTOCOL_VERSION,
    Decoder,
    FirmwareFault,
    HelloAckFrame,
    HelloFrame,
    SensorFrame,
    StatusFlags,
    StatusFrame,
    encode,
)
from gateway.rig.serial.driver import SerialRigConfig, firmware_limits
from gateway.rig.serial.hostlink import (
    HandshakeError,
    HelloExchange,
    LimitsExchange,
    LimitsRejectedError,
    LinkReceiver,
    check_rig,
)
from gateway.rig.sim import RigParams, SimRig
from training.envelope import Envelope


class Wire:
    """The firmware one period at a time; what it sends comes back as bytes."""

    def __init__(self, fw: Firmware) -> None:
        self.fw, self.t, self.decoder = fw, 0.0, Decoder()

    def send(self, data: bytes) -> list:  # type: ignore[type-arg]
        self.t += 1e-3
        back = b"".join(encode(f) for f in self.fw.step(data, self.t))
        return self.decoder.feed(back)


def firmware(**kw: object) -> Firmware:
    return Firmware(SimRig(RigParams().without_limbs(), None), **kw)  # type: ignore[arg-type]


def answer(exchange: HelloExchange, frames: list) -> object:  # type: ignore[type-arg]
    found = None
    for f in frames:
        found = exchange.take(f) or found
    return found


def test_the_handshake_returns_the_rigs_ratios_and_its_hard_limits() -> None:
    wire = Wire(firmware(hard_limits_counts=(-1000, 5000, -1000, 5000)))
    ex = HelloExchange("emu", nonce=0x1234)
    info = answer(ex, wire.send(ex.request(seq=7)))
    assert info is not None
    assert info.gear_ratios == (66.0, 66.0) and info.protocol_version == PROTOCOL_VERSION
    assert isinstance(info.hard_limits, Envelope)
    check_rig("emu", info, (66.0, 66.0))
    with pytest.raises(HandshakeError, match="gear ratios"):
        check_rig("emu", info, (50.0, 66.0))


def test_an_answer_to_another_hello_is_not_ours() -> None:
    wire = Wire(firmware())
    old = HelloExchange("emu", nonce=1)
    frames = wire.send(old.request(seq=1))
    assert answer(HelloExchange("emu", nonce=2), frames) is None
    assert answer(old, frames) is not None


def test_another_protocol_version_is_refused_with_both_versions_named() -> None:
    wire = Wire(firmware(protocol_version=PROTOCOL_VERSION + 1))
    ex = HelloExchange("emu", nonce=5)
    with pytest.raises(HandshakeError, match=f"v{PROTOCOL_VERSION}"):
        answer(ex, wire.send(ex.request(seq=1)))


def limits_frame(seq: int, limits: SafetyLimits = SafetyLimits()) -> object:
    return firmware_limits(limits, (66.0, 66.0), SerialRigConfig(), seq)


def test_limits_are_loaded_when_the_status_acknowledging_their_seq_says_so() -> None:
    wire = Wire(firmware())
    hello = HelloExchange("emu", nonce=9)
    assert answer(hello, wire.send(hello.request(seq=1))) is not None
    seen: list[StatusFrame] = []
    ex = LimitsExchange("emu", limits_frame(2), seen.append)  # type: ignore[arg-type]
    loaded = False
    rx = ex.request()
    for _ in range(5):  # the STATUS that acks it comes within a period or two
        loaded = any(ex.take(f) for f in wire.send(rx)) or loaded
        rx = b""
        if loaded:
            break
    assert loaded and seen and seen[-1].ack_seq == 2


def test_limits_the_firmware_refuses_raise_with_its_fault() -> None:
    wire = Wire(firmware(hard_limits_counts=(-10, 10, -10, 10)))
    hello = HelloExchange("emu", nonce=3)
    assert answer(hello, wire.send(hello.request(seq=1))) is not None
    ex = LimitsExchange("emu", limits_frame(2), lambda st: None)  # type: ignore[arg-type]
    with pytest.raises(LimitsRejectedError, match="rejected"):
        rx = ex.request()
        for _ in range(5):
            for f in wire.send(rx):
                ex.take(f)
            rx = b""


# ------------------------------------------------------ per-tick receive checks


def wire(*frames: object) -> list:  # type: ignore[type-arg]
    """Frames as the driver gets them: encoded to bytes, decoded back."""
    return Decoder().feed(b"".join(encode(f) for f in frames))  # type: ignore[arg-type]


def sensor(seq: int, t_us: int, cmd_seq: int = 0) -> SensorFrame:
    return SensorFrame(seq=seq, t_us=t_us, counts_1=0, counts_2=0, current_ma=0, cmd_seq=cmd_seq)


def test_a_gap_in_the_rigs_sequence_is_counted_and_duplicates_are_never_acted_on() -> None:
    rx = LinkReceiver()
    newest = rx.take(wire(sensor(10, 1000), sensor(11, 2000), sensor(14, 5000)))
    assert newest is not None and newest.seq == 14
    assert (rx.frames, rx.seq_gaps, rx.lost_frames, rx.skipped_frames) == (3, 1, 2, 2)
    # A repeated and an older frame: counted by the tracker, not returned.
    assert rx.take(wire(sensor(14, 5000), sensor(12, 3000))) is None
    assert rx.counters()["duplicates"] + rx.counters()["stale"] == 2
    assert rx.frames == 3


def test_a_newer_frame_in_a_later_batch_of_the_same_tick_skips_the_earlier_one() -> None:
    rx = LinkReceiver()
    first = rx.take(wire(sensor(1, 1000)))
    second = rx.take(wire(sensor(2, 2000)), first)
    assert second is not None and second.seq == 2 and rx.skipped_frames == 1


def test_a_command_that_missed_its_period_shows_in_the_echo_as_late() -> None:
    rx = LinkReceiver()
    rx.take(wire(sensor(1, 1000)))
    rx.command_sent(answered_wire_seq=1, seq=100)  # answers SENSOR 1
    rx.take(wire(sensor(2, 2000, cmd_seq=99)))
    rx.command_sent(answered_wire_seq=2, seq=101)
    # SENSOR 3 should echo 100 (the answer to SENSOR 1); it echoes 99: late.
    rx.take(wire(sensor(3, 3000, cmd_seq=99)))
    assert rx.late_commands == 1
    # SENSOR 4 echoes 101, the answer to SENSOR 2: on time.
    rx.take(wire(sensor(4, 4000, cmd_seq=101)))
    assert rx.late_commands == 1


def test_the_sample_seq_follows_the_firmware_clock_and_never_goes_back() -> None:
    rx = LinkReceiver()
    seqs = [rx.sample_seq(f) for f in wire(sensor(1, 5_000), sensor(2, 6_000), sensor(3, 9_000))]
    assert seqs == [1, 2, 5]  # a 3 ms jump is two skipped periods for the engine
    # The rig rebooted (its clock restarted): a new handshake, the seq carries on.
    rx.new_firmware_session()
    assert [rx.sample_seq(f) for f in wire(sensor(1, 0), sensor(2, 1_000))] == [6, 7]
    # Two frames in one firmware period still get distinct, rising seqs.
    assert rx.sample_seq(sensor(3, 1_200)) == 8


def test_limits_load_on_the_acknowledging_status_and_each_new_fault_is_reported_once() -> None:
    faults: list[int] = []
    rx = LinkReceiver(on_fault=lambda st: faults.append(st.fault))
    rx.limits_sent(seq=42)
    loaded = int(StatusFlags.LIMITS_LOADED)
    rx.take(wire(StatusFrame(seq=1, t_us=0, status=0, flags=loaded, ack_seq=41)))
    assert not rx.limits_loaded  # acks another frame
    rx.take(wire(StatusFrame(seq=2, t_us=0, status=0, flags=loaded, ack_seq=42)))
    assert rx.limits_loaded
    watchdog = int(FirmwareFault.WATCHDOG)
    rx.take(wire(*(StatusFrame(seq=s, t_us=0, status=0, fault=watchdog) for s in (3, 4))))
    assert faults == [watchdog]  # latched on the rig: reported once, not per frame
    assert not rx.limits_loaded  # a STATUS without LIMITS_LOADED: the rig forgot them
    assert rx.counters()["firmware_fault"] == watchdog and rx.status_frames == 4


def test_a_frame_the_host_never_expects_is_counted_as_unexpected() -> None:
    rx = LinkReceiver()
    hello = HelloFrame(5, PROTOCOL_VERSION, 1)  # the rig never sends HELLO
    ack = HelloAckFrame(6, PROTOCOL_VERSION, 1, "fw", 66.0, 66.0)
    rx.take(wire(hello, ack))
    assert rx.unexpected_frames == 1  # a late HELLO_ACK is an answer to a retry, not noise
