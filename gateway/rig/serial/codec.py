"""Sans-I/O codec for the rig ↔ gateway serial protocol (docs/serial-protocol.md).

Bytes in, frames out — no file descriptors, no clocks, no threads — in the
style of the websockets library's protocol core, so the pyserial driver, the
pty firmware emulator and the tests are thin shells around the same code.

Wire frame (protocol version :data:`PROTOCOL_VERSION`)::

    COBS( type:u8 | seq:u16 | body | crc:u16 ) 0x00

All multi-byte fields are little-endian. The CRC is CRC-16/CCITT-FALSE
(poly 0x1021, init 0xFFFF, no reflection, xorout 0) over ``type | seq | body``.

Speed matters: the host decodes 1,000 sensor frames and encodes 1,000 command
frames a second inside the real-time budget, so everything on the hot path is
precompiled: one :class:`struct.Struct` per frame type, the CRC is
:func:`binascii.crc_hqx` (C, CRC-16/XMODEM with a caller-chosen init, which
with init 0xFFFF *is* CCITT-FALSE), and COBS uses ``bytes.split`` to encode and
a short walk over the code bytes to decode. Frames are ``NamedTuple``\\ s:
immutable and about 6× cheaper to build than frozen dataclasses.
"""

from __future__ import annotations

import enum
import math
import struct
from binascii import crc_hqx
from collections.abc import Callable, Iterable
from typing import NamedTuple

from gateway.rig.base import COUNTS_PER_MOTOR_REV, Command, SensorSample, StatusBits

__all__ = [
    "DUTY_SCALE",
    "MAX_ENCODED_FRAME",
    "PROTOCOL_VERSION",
    "SEQ_MODULUS",
    "CodecError",
    "CommandFlags",
    "CommandFrame",
    "Decoder",
    "FirmwareFault",
    "Frame",
    "FrameType",
    "HardLimitsFrame",
    "HelloAckFrame",
    "HelloFrame",
    "LimitsFrame",
    "SensorFrame",
    "SequenceTracker",
    "StatusFlags",
    "StatusFrame",
    "cobs_decode",
    "cobs_encode",
    "crc16_ccitt_false",
    "decode_payload",
    "encode",
    "encode_many",
    "encode_payload",
]

#: Bumped on any incompatible change of a frame layout or of the semantics.
PROTOCOL_VERSION = 1
#: Sequence numbers are u16 and wrap (65.5 s at 1 kHz).
SEQ_MODULUS = 1 << 16
#: duty ±1.0 ↔ ±32767 on the wire (−32768 is never sent).
DUTY_SCALE = 32767
#: Longest valid COBS-encoded frame (without the 0x00 delimiter) that the
#: decoder accepts by default. Every v1 frame is ≤ 42 bytes; the headroom keeps
#: the COBS fast path valid (no 254-byte blocks) for additive minor changes.
MAX_ENCODED_FRAME = 254

_I16_MIN, _I16_MAX = -(1 << 15), (1 << 15) - 1


class CodecError(ValueError):
    """A payload or COBS block that is not a valid frame (only raised by the
    explicit helpers; :meth:`Decoder.feed` counts errors instead)."""


class FrameType(enum.IntEnum):
    """First payload byte. Host → rig below 0x80, rig → host from 0x80."""

    HELLO = 0x01
    LIMITS = 0x02
    COMMAND = 0x03
    HELLO_ACK = 0x81
    STATUS = 0x82
    SENSOR = 0x83
    HARD_LIMITS = 0x84


class CommandFlags(enum.IntFlag):
    """``flags`` byte of a command frame. Reserved bits must be zero."""

    NONE = 0
    BRIDGE_ENABLE = 1 << 0
    RELAY_CLOSE = 1 << 1
    CLEAR_FAULT = 1 << 2


_BRIDGE = int(CommandFlags.BRIDGE_ENABLE)
_RELAY = int(CommandFlags.RELAY_CLOSE)
_CLEAR = int(CommandFlags.CLEAR_FAULT)
_INFS = (math.inf, -math.inf)


class StatusFlags(enum.IntFlag):
    """``flags`` byte of a status frame (firmware session state)."""

    NONE = 0
    HANDSHAKE_DONE = 1 << 0  # a compatible HELLO was acknowledged
    LIMITS_LOADED = 1 << 1  # a valid LIMITS frame is in force
    WATCHDOG_ARMED = 1 << 2  # a valid command arrived since the limits loaded


class FirmwareFault(enum.IntEnum):
    """Why the firmware latched its safe state (status frame ``fault``)."""

    NONE = 0
    WATCHDOG = 1  # no valid command for watchdog_ms
    POSITION_LIMIT_1 = 2
    POSITION_LIMIT_2 = 3
    OVERCURRENT = 4
    ACCEL_LIMIT_1 = 5
    ACCEL_LIMIT_2 = 6
    ESTOP_BUTTON = 7
    NO_LIMITS = 8  # outputs requested before a valid LIMITS frame
    BAD_LIMITS = 9  # LIMITS frame rejected (min ≥ max, zero current, ...)
    VERSION_MISMATCH = 10
    INTERNAL = 255


# --------------------------------------------------------------------------
# CRC and COBS
# --------------------------------------------------------------------------


def crc16_ccitt_false(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE of ``data`` (check value of b"123456789" is 0x29B1)."""
    return crc_hqx(data, crc)


def cobs_encode(data: bytes) -> bytes:
    """COBS-encode ``data`` (no trailing delimiter); output contains no 0x00."""
    if len(data) < 254:
        # Fast path: no block can reach 254 bytes, so every zero-separated
        # part becomes exactly one (length + 1, part) block.
        parts = data.split(b"\x00")
        return b"".join([_CODE_BYTE[len(p) + 1] + p for p in parts])
    out = bytearray()
    parts = data.split(b"\x00")
    last = len(parts) - 1
    for k, part in enumerate(parts):
        full_blocks_only = k == last and len(part) > 0 and len(part) % 254 == 0
        while len(part) >= 254:
            out.append(0xFF)
            out += part[:254]
            part = part[254:]
        if not full_blocks_only:
            # A 0xFF block implies no zero, so the data's final run of 254·k
            # bytes needs no closing empty block (canonical COBS).
            out.append(len(part) + 1)
            out += part
    return bytes(out)


_CODE_BYTE = [bytes((i,)) for i in range(256)]


def cobs_decode(block: bytes) -> bytes:
    """Decode one COBS block (without the delimiter); raise CodecError if invalid."""
    if not block or 0 in block:
        raise CodecError("COBS block is empty or contains 0x00")
    out = _cobs_decode_nz(block)
    if out is None:
        raise CodecError("COBS block is truncated")
    return out


def _cobs_decode_nz(block: bytes) -> bytes | None:
    """Decode a non-empty block known to hold no 0x00; None if malformed.

    Fast path: when no code byte is 0xFF, the decoded data is the block minus
    its first byte with every later code byte replaced by 0x00, so one walk
    over the code bytes (one per zero in the data) does it.
    """
    n = len(block)
    code = block[0]
    if code == 0xFF:
        return _cobs_decode_slow(block)
    j = code
    if j == n:
        return block[1:]
    buf = bytearray(block)
    while j < n:
        code = buf[j]
        if code == 0xFF:
            return _cobs_decode_slow(block)
        buf[j] = 0
        j += code
    if j != n:
        return None
    del buf[0]
    return bytes(buf)


def _cobs_decode_slow(block: bytes) -> bytes | None:
    out = bytearray()
    n = len(block)
    i = 0
    while i < n:
        code = block[i]
        end = i + code
        if end > n:
            return None
        out += block[i + 1 : end]
        i = end
        if code != 0xFF and i < n:
            out.append(0)
    return bytes(out)


# --------------------------------------------------------------------------
# Frames
# --------------------------------------------------------------------------


class HelloFrame(NamedTuple):
    """Host → rig: open a session. The rig answers with :class:`HelloAckFrame`,
    resets to its safe state and forgets any limits."""

    seq: int
    protocol_version: int = PROTOCOL_VERSION
    nonce: int = 0  # echoed in the ack so a stale ack is recognisable


class HelloAckFrame(NamedTuple):
    """Rig → host: answer to HELLO, describing the rig."""

    seq: int
    protocol_version: int
    nonce: int
    firmware_id: str  # ASCII, ≤ 16 bytes
    gear_ratio_1: float  # float32 on the wire
    gear_ratio_2: float
    counts_per_rev: int = COUNTS_PER_MOTOR_REV  # motor-side, quadrature
    sample_rate_hz: int = 1000
    torque_channels: int = 0  # bit 0: side 1 fitted, bit 1: side 2 fitted
    accepted: bool = True  # False: incompatible version, rig stays silent


class HardLimitsFrame(NamedTuple):
    """Rig → host, optional, just before HELLO_ACK: the firmware's own hard
    position limits (motor counts, as in LIMITS). The host never sets limits
    beyond them, and the firmware refuses a LIMITS frame that does
    (``BAD_LIMITS``). Firmware without hard limits does not send it; a host
    that does not know the type counts it as ``unknown_type`` and goes on."""

    seq: int
    nonce: int  # the HELLO's nonce, as in HELLO_ACK
    pos_min_1: int
    pos_max_1: int
    pos_min_2: int
    pos_max_2: int


class LimitsFrame(NamedTuple):
    """Host → rig at session start: the firmware's own, independent limits."""

    seq: int
    pos_min_1: int  # motor counts
    pos_max_1: int
    pos_min_2: int
    pos_max_2: int
    current_limit_ma: int
    accel_limit_1: int  # motor counts / s²
    accel_limit_2: int
    watchdog_ms: int = 5

    @classmethod
    def from_si(
        cls,
        seq: int,
        *,
        position_limits_rad: tuple[tuple[float, float], tuple[float, float]],
        gear_ratios: tuple[float, float],
        current_limit_a: float,
        accel_limit_rad_s2: float,
        watchdog_s: float = 0.005,
        counts_per_rev: int = COUNTS_PER_MOTOR_REV,
    ) -> LimitsFrame:
        """Build from handle-side SI limits (rad, A, rad/s², s)."""
        k1 = counts_per_rev * gear_ratios[0] / (2 * math.pi)
        k2 = counts_per_rev * gear_ratios[1] / (2 * math.pi)
        (lo1, hi1), (lo2, hi2) = position_limits_rad
        # Outwards, except within 1e-6 count of a whole count: a limit that came
        # from counts (HARD_LIMITS) must map back to those counts, not one beyond.
        eps = 1e-6
        return cls(
            seq,
            math.floor(lo1 * k1 + eps),
            math.ceil(hi1 * k1 - eps),
            math.floor(lo2 * k2 + eps),
            math.ceil(hi2 * k2 - eps),
            round(current_limit_a * 1000),
            round(accel_limit_rad_s2 * k1),
            round(accel_limit_rad_s2 * k2),
            max(1, round(watchdog_s * 1000)),
        )


class CommandFrame(NamedTuple):
    """Host → rig, one per sensor frame."""

    seq: int
    duty: int  # −32767..32767 ↔ −1..1
    flags: int = 0  # CommandFlags
    sensor_seq: int = 0  # seq of the sensor frame this command answers

    @property
    def bridge_enabled(self) -> bool:
        return bool(self.flags & CommandFlags.BRIDGE_ENABLE)

    @property
    def relay_closed(self) -> bool:
        return bool(self.flags & CommandFlags.RELAY_CLOSE)

    @property
    def clear_fault(self) -> bool:
        return bool(self.flags & CommandFlags.CLEAR_FAULT)

    @classmethod
    def from_command(cls, cmd: Command, seq: int, sensor_seq: int = 0) -> CommandFrame:
        """Quantise a :class:`Command`. Duty is clamped to [−1, 1]; a non-finite
        duty becomes 0 with the bridge disabled (never send garbage power)."""
        d = cmd.duty
        flags = (_RELAY if cmd.relay_closed else 0) | (_CLEAR if cmd.clear_fault else 0)
        if d != d or d in _INFS:
            raw = 0  # bridge stays off
        else:
            if d >= 1.0:
                raw = DUTY_SCALE
            elif d <= -1.0:
                raw = -DUTY_SCALE
            else:
                raw = round(d * DUTY_SCALE)
            if cmd.bridge_enabled:
                flags |= _BRIDGE
        return cls(seq, raw, flags, sensor_seq)

    def to_command(self) -> Command:
        """The command as the firmware applies it (duty clamped to ±1)."""
        return Command(
            duty=max(-1.0, min(1.0, self.duty / DUTY_SCALE)),
            bridge_enabled=self.bridge_enabled,
            relay_closed=self.relay_closed,
            clear_fault=self.clear_fault,
        )


class StatusFrame(NamedTuple):
    """Rig → host: fault/status report, on every change, in reply to HELLO and
    LIMITS (``ack_seq`` = their seq), and every 100 ms as a heartbeat."""

    seq: int
    t_us: int
    status: int  # StatusBits
    fault: int = 0  # FirmwareFault
    flags: int = 0  # StatusFlags
    ack_seq: int = 0  # seq of the host frame that prompted this report
    detail: int = 0  # fault-specific (offending counts, mA, ...)
    rx_crc_errors: int = 0  # firmware receive counters, u16 wrapping
    rx_framing_errors: int = 0
    rx_seq_gaps: int = 0


class SensorFrame(NamedTuple):
    """Rig → host, every 1 ms."""

    seq: int
    t_us: int  # firmware clock, µs since boot, u64
    counts_1: int  # motor-side encoder counts, int32
    counts_2: int
    current_ma: int  # loop current, mA, int16
    torque_1_mnm: int = 0  # handle-side torque, mN·m; valid iff TORQUE_CHANNELS
    torque_2_mnm: int = 0
    status: int = 0  # StatusBits
    cmd_seq: int = 0  # seq of the last command applied

    def to_sample(self, seq: int | None = None) -> SensorSample:
        """Convert to SI. ``seq`` overrides the wire seq (e.g. the unwrapped
        :attr:`SequenceTracker.extended`)."""
        status = self.status
        if status & _TORQUE_BIT:
            t1: float | None = self.torque_1_mnm * 1e-3
            t2: float | None = self.torque_2_mnm * 1e-3
        else:
            t1 = t2 = None
        return SensorSample(
            self.seq if seq is None else seq,
            self.t_us * 1e-6,
            self.counts_1,
            self.counts_2,
            self.current_ma * 1e-3,
            StatusBits(status),
            t1,
            t2,
        )

    @classmethod
    def from_sample(
        cls, sample: SensorSample, cmd_seq: int = 0, seq: int | None = None
    ) -> SensorFrame:
        """Quantise a :class:`SensorSample` (used by the firmware emulator).
        Current and torques saturate at the int16 range."""
        t1 = sample.torque_1_nm
        t2 = sample.torque_2_nm
        status = int(sample.status)
        if t1 is None and t2 is None:
            status &= ~_TORQUE_BIT
        return cls(
            (sample.seq if seq is None else seq) % SEQ_MODULUS,
            max(0, round(sample.t_s * 1e6)),
            sample.counts_1,
            sample.counts_2,
            _sat16(sample.loop_current_a * 1e3),
            _sat16((t1 or 0.0) * 1e3),
            _sat16((t2 or 0.0) * 1e3),
            status,
            cmd_seq % SEQ_MODULUS,
        )


def _sat16(x: float) -> int:
    if x != x:
        return 0
    if x >= _I16_MAX:
        return _I16_MAX
    if x <= _I16_MIN:
        return _I16_MIN
    return round(x)


_TORQUE_BIT = int(StatusBits.TORQUE_CHANNELS)

Frame = (
    HelloFrame
    | HelloAckFrame
    | LimitsFrame
    | CommandFrame
    | StatusFrame
    | SensorFrame
    | HardLimitsFrame
)

# Layouts: "<" little-endian, no padding. The header (type:u8, seq:u16) is part
# of each struct; bodies are documented field by field in docs/serial-protocol.md.
_FORMATS: dict[FrameType, str] = {
    FrameType.HELLO: "<BHHI",
    FrameType.HELLO_ACK: "<BHHI16sffHHB?",
    FrameType.LIMITS: "<BHiiiiHIIH",
    FrameType.COMMAND: "<BHhBH",
    FrameType.STATUS: "<BHQHBBHiHHH",
    FrameType.SENSOR: "<BHQiihhhHH",
    FrameType.HARD_LIMITS: "<BHIiiii",
}
_CLASSES: dict[FrameType, type[NamedTuple]] = {
    FrameType.HELLO: HelloFrame,
    FrameType.HELLO_ACK: HelloAckFrame,
    FrameType.LIMITS: LimitsFrame,
    FrameType.COMMAND: CommandFrame,
    FrameType.STATUS: StatusFrame,
    FrameType.SENSOR: SensorFrame,
    FrameType.HARD_LIMITS: HardLimitsFrame,
}
_STRUCTS = {t: struct.Struct(f) for t, f in _FORMATS.items()}
#: Same layouts without the type byte, for unpack_from(payload, 1).
_BODY_STRUCTS = {t: struct.Struct("<" + f[2:]) for t, f in _FORMATS.items()}
_CRC = struct.Struct("<H")


def _decode_hello_ack(values: tuple[object, ...]) -> HelloAckFrame:
    v = list(values)
    raw = v[3]
    assert isinstance(raw, bytes)
    v[3] = raw.rstrip(b"\x00").decode("ascii", "replace")
    return HelloAckFrame(*v)  # type: ignore[arg-type]


#: type byte → (payload length incl. CRC, unpacker, builder from field tuple).
_DECODERS: dict[int, tuple[int, Callable[[bytes, int], tuple[object, ...]], Callable[..., Frame]]]
_DECODERS = {}
for _t, _s in _BODY_STRUCTS.items():
    _builder: Callable[..., Frame] = (
        _decode_hello_ack if _t is FrameType.HELLO_ACK else _CLASSES[_t]._make  # type: ignore[assignment]
    )
    _DECODERS[int(_t)] = (1 + _s.size + 2, _s.unpack_from, _builder)
del _t, _s, _builder

_PACKERS: dict[type, tuple[int, Callable[..., bytes]]] = {
    _CLASSES[t]: (int(t), s.pack) for t, s in _STRUCTS.items()
}


def encode_payload(frame: Frame) -> bytes:
    """``type | seq | body | crc`` (before COBS). Raises ValueError if a field
    is out of its wire range."""
    try:
        ftype, pack = _PACKERS[type(frame)]
    except KeyError:
        raise TypeError(f"not a frame: {type(frame).__name__}") from None
    try:
        if ftype == FrameType.HELLO_ACK:
            assert isinstance(frame, HelloAckFrame)
            fw = frame.firmware_id.encode("ascii")
            if len(fw) > 16:
                raise ValueError("firmware_id longer than 16 bytes")
            body = pack(ftype, *frame[:3], fw, *frame[4:])
        else:
            body = pack(ftype, *frame)
    except struct.error as exc:
        raise ValueError(f"{type(frame).__name__}: {exc}") from None
    return body + _CRC.pack(crc_hqx(body, 0xFFFF))


def encode(frame: Frame) -> bytes:
    """Wire bytes of one frame: COBS(payload) followed by the 0x00 delimiter."""
    return cobs_encode(encode_payload(frame)) + b"\x00"


def encode_many(frames: Iterable[Frame]) -> bytes:
    """Concatenated wire bytes of several frames."""
    return b"".join([encode(f) for f in frames])


def decode_payload(payload: bytes) -> Frame:
    """Parse one decoded payload (after COBS); raise CodecError if invalid."""
    n = len(payload)
    if n < 5:
        raise CodecError("payload too short")
    if crc_hqx(payload[:-2], 0xFFFF) != payload[-2] | (payload[-1] << 8):
        raise CodecError("CRC mismatch")
    spec = _DECODERS.get(payload[0])
    if spec is None:
        raise CodecError(f"unknown frame type 0x{payload[0]:02x}")
    size, unpack, build = spec
    if n != size:
        raise CodecError(f"frame type 0x{payload[0]:02x}: length {n}, expected {size}")
    return build(unpack(payload, 1))


# --------------------------------------------------------------------------
# Stream decoder
# --------------------------------------------------------------------------


class Decoder:
    """Incremental decoder: feed it whatever the port returned, get frames.

    Never raises on bad input; every rejected block is counted once in exactly
    one of :attr:`framing_errors` (bad COBS, wrong length for its type, too
    short), :attr:`crc_errors`, :attr:`unknown_type` or :attr:`oversize`
    (longer than ``max_frame`` before its delimiter; the rest up to the next
    0x00 is skipped). Resynchronisation is immediate: the first 0x00 after any
    garbage ends it, and the next frame decodes.
    """

    __slots__ = (
        "_buf",
        "_discarding",
        "bytes_in",
        "crc_errors",
        "frames",
        "framing_errors",
        "max_frame",
        "oversize",
        "unknown_type",
    )

    def __init__(self, max_frame: int = MAX_ENCODED_FRAME) -> None:
        self.max_frame = max_frame
        self._buf = b""
        self._discarding = False
        self.frames = 0
        self.bytes_in = 0
        self.crc_errors = 0
        self.framing_errors = 0
        self.oversize = 0
        self.unknown_type = 0

    @property
    def errors(self) -> int:
        """All rejected blocks."""
        return self.crc_errors + self.framing_errors + self.oversize + self.unknown_type

    @property
    def pending(self) -> int:
        """Bytes buffered while waiting for a delimiter."""
        return len(self._buf)

    def stats(self) -> dict[str, int]:
        """Counters as a plain dict (for the websocket ``state`` message)."""
        return {
            "frames": self.frames,
            "bytes_in": self.bytes_in,
            "crc_errors": self.crc_errors,
            "framing_errors": self.framing_errors,
            "oversize": self.oversize,
            "unknown_type": self.unknown_type,
        }

    def reset(self) -> None:
        """Drop buffered bytes (e.g. after reopening the port); keep counters."""
        self._buf = b""
        self._discarding = False

    def feed(self, data: bytes | bytearray | memoryview) -> list[Frame]:
        """Consume ``data``; return the frames it completed, in order."""
        if not data:
            return []
        if not isinstance(data, bytes):
            data = bytes(data)
        self.bytes_in += len(data)
        if self._discarding:
            i = data.find(0)
            if i < 0:
                return []
            data = data[i + 1 :]
            self._discarding = False
        if self._buf:
            data = self._buf + data
        parts = data.split(b"\x00")
        tail = parts.pop()
        out: list[Frame] = []
        max_frame = self.max_frame
        decoders = _DECODERS
        for block in parts:
            n = len(block)
            if n == 0:
                continue  # idle delimiters are allowed between frames
            if n > max_frame:
                self.oversize += 1
                continue
            payload = _cobs_decode_nz(block)
            if payload is None or len(payload) < 5:
                self.framing_errors += 1
                continue
            if crc_hqx(payload[:-2], 0xFFFF) != payload[-2] | (payload[-1] << 8):
                self.crc_errors += 1
                continue
            spec = decoders.get(payload[0])
            if spec is None:
                self.unknown_type += 1
                continue
            size, unpack, build = spec
            if len(payload) != size:
                self.framing_errors += 1
                continue
            out.append(build(unpack(payload, 1)))
        self.frames += len(out)
        if len(tail) > max_frame:
            self.oversize += 1
            self._discarding = True
            tail = b""
        self._buf = tail
        return out


# --------------------------------------------------------------------------
# Sequence numbers
# --------------------------------------------------------------------------


class SequenceTracker:
    """Counts lost, duplicate and stale frames of one direction's u16 sequence.

    ``update(seq)`` returns how many frames are missing just before this one
    (0 when in order) or −1 when the frame is a duplicate or older than the
    last one (half the sequence space behind, modulo wraparound): such a frame
    should not be acted on. :attr:`extended` is the last in-order seq unwrapped
    to a monotonic integer.
    """

    __slots__ = ("_ext", "_last", "duplicates", "gaps", "lost", "modulus", "received", "stale")

    def __init__(self, modulus: int = SEQ_MODULUS) -> None:
        if modulus < 2:
            raise ValueError("modulus must be ≥ 2")
        self.modulus = modulus
        self.reset()

    def reset(self) -> None:
        """Forget history (e.g. after a new handshake); the next seq is taken as is."""
        self._last: int | None = None
        self._ext = 0
        self.received = 0
        self.gaps = 0  # gap events
        self.lost = 0  # frames missing in total
        self.duplicates = 0
        self.stale = 0

    @property
    def last(self) -> int | None:
        """Last in-order seq as received (wrapped), or None before the first."""
        return self._last

    @property
    def extended(self) -> int:
        """Last in-order seq, unwrapped (starts at the first seq received)."""
        return self._ext

    def update(self, seq: int) -> int:
        self.received += 1
        last = self._last
        if last is None:
            self._last = seq % self.modulus
            self._ext = self._last
            return 0
        delta = (seq - last) % self.modulus
        if delta == 1:
            self._last = seq % self.modulus
            self._ext += 1
            return 0
        if delta == 0:
            self.duplicates += 1
            return -1
        if delta > self.modulus // 2:
            self.stale += 1
            return -1
        self.gaps += 1
        self.lost += delta - 1
        self._last = seq % self.modulus
        self._ext += delta
        return delta - 1
