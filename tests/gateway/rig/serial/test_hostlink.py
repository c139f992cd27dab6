"""The serial host link's exchanges without a port (gateway/rig/serial/hostlink.py):
byte strings to the sans-I/O firmware emulator and its answer, encoded, back
through a Decoder, as the driver sees them on the wire."""

from __future__ import annotations

import pytest

from gateway.control.safety import SafetyLimits
from gateway.emulator import Firmware
from gateway.rig.serial.codec import PROTOCOL_VERSION, Decoder, StatusFrame, encode
from gateway.rig.serial.driver import SerialRigConfig, firmware_limits
from gateway.rig.serial.hostlink import (
    HandshakeError,
    HelloExchange,
    LimitsExchange,
    LimitsRejectedError,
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
