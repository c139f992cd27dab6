"""The host side of the serial link, without I/O (docs/serial-protocol.md §4, §7).

The handshake (HELLO → HARD_LIMITS? → HELLO_ACK with our nonce), the limits
acknowledgement (LIMITS → the STATUS that acks its seq) and the per-tick
receive checks (:class:`LinkReceiver`: sequence gaps, duplicates, late
commands seen in the sensor echo, the monotonic sample seq, STATUS
accounting) are decided here from decoded frames;
:class:`~gateway.rig.serial.driver.SerialRig` only moves bytes and keeps time.
Like the firmware emulator (gateway/emulator/firmware.py), this is tested with
byte strings, no port (issue 15 item 4).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from gateway.rig.base import COUNTS_PER_MOTOR_REV
from gateway.rig.serial.codec import (
    PROTOCOL_VERSION,
    SEQ_MODULUS,
    FirmwareFault,
    Frame,
    HardLimitsFrame,
    HelloAckFrame,
    HelloFrame,
    LimitsFrame,
    SensorFrame,
    SequenceTracker,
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
    "LinkReceiver",
    "SerialPortError",
    "SerialRigError",
    "check_rig",
    "fault_name",
]

_LIMITS_LOADED = int(StatusFlags.LIMITS_LOADED)
_SEQ_MASK = SEQ_MODULUS - 1
_HALF = SEQ_MODULUS // 2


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


class LinkReceiver:
    """What every received frame means, tick by tick (§4, §7.3), with no I/O.

    :meth:`take` accounts for a batch of decoded frames and returns the newest
    in-order sensor frame; :meth:`sample_seq` turns it into the engine's
    monotonic sample seq; :meth:`command_sent` and :meth:`limits_sent` tell it
    what went out, so it can spot late commands in the sensor echo and the
    STATUS that acknowledges the limits. Counters are plain ints, read from
    other threads without locking. Runs on the tick thread: no enum calls,
    no allocation beyond the deque's fixed slots.
    """

    __slots__ = (
        "_limits_seq",
        "_recent_cmds",
        "_s1",
        "_s2",
        "_seq_base",
        "_seq_ext",
        "_t0_us",
        "frames",
        "late_commands",
        "limits_loaded",
        "lost_frames",
        "on_fault",
        "rx",
        "seq_gaps",
        "skipped_frames",
        "status",
        "status_frames",
        "unexpected_frames",
    )

    def __init__(self, on_fault: Callable[[StatusFrame], None] | None = None) -> None:
        #: Told of each new firmware fault (the driver logs it; rare, so on the tick is fine).
        self.on_fault = on_fault
        #: The rig has one sequence counter for all its frames (§4).
        self.rx = SequenceTracker()
        self.frames = 0
        self.seq_gaps = 0
        self.lost_frames = 0
        self.skipped_frames = 0
        self.status_frames = 0
        self.unexpected_frames = 0
        self.late_commands = 0
        #: Last STATUS frame from the firmware (fault code, flags, rx counters).
        self.status: StatusFrame | None = None
        #: The firmware acknowledged the newest LIMITS frame (STATUS LIMITS_LOADED).
        self.limits_loaded = False
        self._limits_seq: int | None = None
        self._s1 = -1  # wire seqs of the last two sensor frames (echo check)
        self._s2 = -1
        self._recent_cmds: deque[tuple[int, int]] = deque(maxlen=4)  # (answers, seq)
        self._seq_ext = 0  # monotonic sample seq across reconnects
        self._seq_base = 1
        self._t0_us: int | None = None  # firmware clock of the session's first frame

    def new_firmware_session(self) -> None:
        """After a handshake: the rig's sequence numbers restart; our sample seq goes on."""
        self.rx.reset()
        self._recent_cmds.clear()
        self._s1 = self._s2 = -1
        self._t0_us = None

    def restart_gap_accounting(self) -> None:
        """Frames consumed outside the tick (waiting for an ack) were never the engine's."""
        self.rx.reset()

    def take(self, frames: list[Frame], newest: SensorFrame | None = None) -> SensorFrame | None:
        """Account for every frame; return the newest in-order sensor frame.

        ``newest`` is the one an earlier batch of the same tick returned: it is
        counted as skipped when this batch has a newer one.
        """
        rx = self.rx
        for f in frames:
            t = type(f)
            lost = rx.update(f.seq)
            if lost < 0:
                continue  # duplicate or stale: never acted on
            if lost:
                self.seq_gaps += 1
                self.lost_frames += lost
                self._s1 = self._s2 = -1  # echo history broken
            if t is SensorFrame:
                assert isinstance(f, SensorFrame)
                self.frames += 1
                if self._s2 >= 0:
                    self._check_echo(f, self._s2)
                self._s2, self._s1 = self._s1, f.seq
                if newest is not None:
                    self.skipped_frames += 1
                newest = f
            elif t is StatusFrame:
                assert isinstance(f, StatusFrame)
                self.on_status(f)
            elif t is not HelloAckFrame and t is not HardLimitsFrame:
                # (an ack or hard limits are a late answer to a HELLO retry)
                self.unexpected_frames += 1
        return newest

    def command_sent(self, answered_wire_seq: int, seq: int) -> None:
        """A COMMAND with ``seq`` went out in answer to SENSOR ``answered_wire_seq``."""
        self._recent_cmds.append((answered_wire_seq, seq))

    def limits_sent(self, seq: int) -> None:
        """A LIMITS frame with ``seq`` went out: the STATUS acking it sets limits_loaded."""
        self._limits_seq = seq
        self.limits_loaded = False

    def _check_echo(self, f: SensorFrame, want: int) -> None:
        # The firmware sends SENSOR k, then applies the newest command received
        # since its previous sample: SENSOR k echoes (cmd_seq) the command that
        # answered SENSOR k−2. An echo older than our answer means that answer
        # missed its period: a late command (as the firmware saw it).
        for answered, seq in self._recent_cmds:
            if answered == want:
                if 0 < ((seq - f.cmd_seq) & _SEQ_MASK) < _HALF:
                    self.late_commands += 1
                return

    def sample_seq(self, f: SensorFrame) -> int:
        """The engine's seq for ``f``: the firmware period index (t_us / 1 ms), offset so
        it stays monotonic across re-handshakes and reboots (the engine counts a jump
        as skipped periods, the supervisor an unchanged seq as a stale frame)."""
        t0 = self._t0_us
        if t0 is None:
            t0 = self._t0_us = f.t_us
            self._seq_base = self._seq_ext + 1
        ext = self._seq_base + round((f.t_us - t0) * 1e-3)
        if ext <= self._seq_ext:
            ext = self._seq_ext + 1
        self._seq_ext = ext
        return ext

    def on_status(self, st: StatusFrame) -> None:
        """Take a STATUS frame: limits acknowledgement, and ``on_fault`` for a new fault."""
        self.status_frames += 1
        prev = self.status
        self.status = st
        if self._limits_seq is not None and st.ack_seq == self._limits_seq:
            self.limits_loaded = bool(st.flags & _LIMITS_LOADED)
            self._limits_seq = None
        elif not st.flags & _LIMITS_LOADED:
            self.limits_loaded = False
        if st.fault and (prev is None or prev.fault != st.fault) and self.on_fault is not None:
            self.on_fault(st)

    def counters(self) -> dict[str, int]:
        """This side's share of the link counters (``loop.comms``)."""
        st = self.status
        return {
            "frames": self.frames,
            "seq_gaps": self.seq_gaps,
            "lost_frames": self.lost_frames,
            "duplicates": self.rx.duplicates,
            "stale": self.rx.stale,
            "skipped_frames": self.skipped_frames,
            "late_commands": self.late_commands,
            "status_frames": self.status_frames,
            "unexpected_frames": self.unexpected_frames,
            "firmware_fault": 0 if st is None else st.fault,
            "firmware_rx_crc_errors": 0 if st is None else st.rx_crc_errors,
            "firmware_rx_framing_errors": 0 if st is None else st.rx_framing_errors,
            "firmware_rx_seq_gaps": 0 if st is None else st.rx_seq_gaps,
        }
