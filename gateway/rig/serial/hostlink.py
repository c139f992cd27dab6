"""The host side of the serial link's exchanges, without I/O (docs/serial-protocol.md §7).

The handshake (HELLO → HARD_LIMITS? → HELLO_ACK with our nonce) and the limits
acknowledgement (LIMITS → the STATUS that acks its seq) are decided here from
decoded frames; :class:`~gateway.rig.serial.driver.SerialRig` only moves bytes
and keeps time. Like the firmware emulator (gateway/emulator/firmware.py), this
is tested with byte strings, no port (issue 15 item 4).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from gateway.rig.base import COUNTS_PER_MOTOR_REV
from gateway.rig.serial.codec import (
    PROTOCOL_VERSION,
    FirmwareFault,
    Frame,
    HardLimitsFrame,
    HelloAckFrame,
    HelloFrame,
    LimitsFrame,
    StatusFlags,
    StatusFrame,
    encode,
)
from training.envelope import Envelope

__all__ = [
    "FirmwareInfo",
    "HandshakeError",
    "HelloExchange",
    "LimitsExchange",
    "LimitsRejectedError",
    "SerialPortError",
    "SerialRigError",
    "check_rig",
    "fault_name",
]

_LIMITS_LOADED = int(StatusFlags.LIMITS_LOADED)


class SerialRigError(RuntimeError):
    """Base of every startup error of the serial rig (the CLI maps it to exit 2).

    ``str(exc)`` is a single line meant for the operator.
    """


class SerialPortError(SerialRigError):
    """The port does not exist, is busy (open elsewhere) or is not a serial device."""


class HandshakeError(SerialRigError):
    """No HELLO_ACK, an incompatible protocol version or an unexpected rig."""


class LimitsRejectedError(SerialRigError):
    """The firmware did not acknowledge or rejected the LIMITS frame."""


@dataclass(frozen=True, slots=True)
class FirmwareInfo:
    """What the rig said about itself in HELLO_ACK."""

    firmware_id: str
    protocol_version: int
    gear_ratios: tuple[float, float]
    counts_per_rev: int
    sample_rate_hz: int
    torque_channels: int
    #: The firmware's own hard position limits (HARD_LIMITS before the ack), if reported.
    hard_limits: Envelope | None = None

    @classmethod
    def from_ack(cls, ack: HelloAckFrame, hard: HardLimitsFrame | None = None) -> FirmwareInfo:
        ratios = (float(ack.gear_ratio_1), float(ack.gear_ratio_2))
        envelope = None
        if hard is not None:
            k1, k2 = (ack.counts_per_rev * n / (2 * math.pi) for n in ratios)
            envelope = Envelope(
                hard.pos_min_1 / k1, hard.pos_max_1 / k1, hard.pos_min_2 / k2, hard.pos_max_2 / k2
            )
        return cls(
            ack.firmware_id,
            ack.protocol_version,
            ratios,
            ack.counts_per_rev,
            ack.sample_rate_hz,
            ack.torque_channels,
            envelope,
        )


def fault_name(code: int) -> str:
    try:
        return FirmwareFault(code).name
    except ValueError:
        return f"code {code}"


class HelloExchange:
    """One HELLO and its answer: :meth:`request` the bytes to send, :meth:`take` each
    decoded frame until it returns the rig's :class:`FirmwareInfo`.

    A late answer to an earlier HELLO (another nonce) is ignored; STATUS frames
    seen meanwhile are kept in :attr:`status` (the newest).
    """

    def __init__(self, port: str, nonce: int) -> None:
        self.port = port
        self.nonce = nonce
        self.status: StatusFrame | None = None
        self._hard: HardLimitsFrame | None = None

    def request(self, seq: int) -> bytes:
        return encode(HelloFrame(seq, PROTOCOL_VERSION, self.nonce))

    def take(self, f: Frame) -> FirmwareInfo | None:
        """The rig's answer once its HELLO_ACK came; HandshakeError if it speaks another
        protocol version."""
        if type(f) is HelloAckFrame and f.nonce == self.nonce:
            if not f.accepted or f.protocol_version != PROTOCOL_VERSION:
                raise HandshakeError(
                    f"serial rig {self.port}: firmware {f.firmware_id!r} speaks "
                    f"protocol v{f.protocol_version}, gateway speaks "
                    f"v{PROTOCOL_VERSION}"
                )
            return FirmwareInfo.from_ack(f, self._hard)
        if type(f) is HardLimitsFrame and f.nonce == self.nonce:
            self._hard = f  # sent just before the ack (§6.8)
        if type(f) is StatusFrame:
            self.status = f
        return None


class LimitsExchange:
    """One LIMITS frame and the STATUS that acknowledges it (its ``ack_seq``).

    :meth:`take` returns True once the firmware has loaded the limits, raises
    LimitsRejectedError when it refused them; every STATUS frame also goes to
    ``on_status`` (the driver's accounting).
    """

    def __init__(
        self, port: str, frame: LimitsFrame, on_status: Callable[[StatusFrame], None]
    ) -> None:
        self.port = port
        self.frame = frame
        self.on_status = on_status

    def request(self) -> bytes:
        """The frame's bytes; LimitsRejectedError if the wire cannot carry them."""
        try:
            return encode(self.frame)
        except ValueError as exc:
            raise LimitsRejectedError(
                f"serial rig {self.port}: limits not encodable: {exc}"
            ) from None

    def take(self, f: Frame) -> bool:
        if type(f) is not StatusFrame:
            return False
        self.on_status(f)
        if f.ack_seq != self.frame.seq:
            return False
        if f.flags & _LIMITS_LOADED and f.fault != FirmwareFault.BAD_LIMITS:
            return True
        raise LimitsRejectedError(
            f"serial rig {self.port}: firmware rejected the limits ({fault_name(f.fault)})"
        )


def check_rig(port: str, info: FirmwareInfo, want: tuple[float, float] | None) -> None:
    """HandshakeError unless the rig is the one expected (gear ratios ``want``) and runs
    at the loop's resolution and rate."""
    if want is not None and any(
        abs(a - b) > 1e-3 for a, b in zip(info.gear_ratios, want, strict=True)
    ):
        raise HandshakeError(
            f"serial rig {port}: gear ratios {info.gear_ratios} reported, {tuple(want)} expected"
        )
    if info.counts_per_rev != COUNTS_PER_MOTOR_REV or info.sample_rate_hz != 1000:
        raise HandshakeError(
            f"serial rig {port}: {info.counts_per_rev} counts/rev at "
            f"{info.sample_rate_hz} Hz unsupported (need {COUNTS_PER_MOTOR_REV} at 1000 Hz)"
        )
