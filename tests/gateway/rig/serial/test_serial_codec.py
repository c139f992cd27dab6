"""Property tests of the sans-I/O serial codec (docs/serial-protocol.md)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gateway.rig.base import Command, SensorSample, StatusBits
from gateway.rig.serial.codec import (
    DUTY_SCALE,
    MAX_ENCODED_FRAME,
    PROTOCOL_VERSION,
    CodecError,
    CommandFlags,
    CommandFrame,
    Decoder,
    Frame,
    FrameType,
    HelloAckFrame,
    HelloFrame,
    LimitsFrame,
    SensorFrame,
    SequenceTracker,
    StatusFrame,
    cobs_decode,
    cobs_encode,
    crc16_ccitt_false,
    decode_payload,
    encode,
    encode_many,
    encode_payload,
)

u8 = st.integers(0, 0xFF)
u16 = st.integers(0, 0xFFFF)
u32 = st.integers(0, 0xFFFF_FFFF)
u64 = st.integers(0, (1 << 64) - 1)
i16 = st.integers(-(1 << 15), (1 << 15) - 1)
i32 = st.integers(-(1 << 31), (1 << 31) - 1)
f32 = st.floats(width=32, allow_nan=False)
ascii16 = st.text(st.characters(min_codepoint=1, max_codepoint=127), max_size=16)

hello = st.builds(HelloFrame, u16, u16, u32)
hello_ack = st.builds(HelloAckFrame, u16, u16, u32, ascii16, f32, f32, u16, u16, u8, st.booleans())
limits = st.builds(LimitsFrame, u16, i32, i32, i32, i32, u16, u32, u32, u16)
command = st.builds(CommandFrame, u16, i16, u8, u16)
status = st.builds(StatusFrame, u16, u64, u16, u8, u8, u16, i32, u16, u16, u16)
sensor = st.builds(SensorFrame, u16, u64, i32, i32, i16, i16, i16, u16, u16)
frames = st.one_of(hello, hello_ack, limits, command, status, sensor)


ALL_FRAME_TYPES = (HelloFrame, HelloAckFrame, LimitsFrame, CommandFrame, StatusFrame, SensorFrame)


def _same(a: Frame, b: Frame) -> bool:
    # NamedTuples compare equal across types with equal fields; the type matters.
    return type(a) is type(b) and a == b


# ---------------------------------------------------------------- primitives


def test_crc_check_value() -> None:
    assert crc16_ccitt_false(b"123456789") == 0x29B1


@pytest.mark.parametrize(
    ("raw", "enc"),
    [
        (b"\x00", b"\x01\x01"),
        (b"\x00\x00", b"\x01\x01\x01"),
        (b"\x00\x11\x00", b"\x01\x02\x11\x01"),
        (b"\x11\x22\x00\x33", b"\x03\x11\x22\x02\x33"),
        (b"\x11\x22\x33\x44", b"\x05\x11\x22\x33\x44"),
        (b"\x11\x00\x00\x00", b"\x02\x11\x01\x01\x01"),
        (bytes(range(1, 255)), b"\xff" + bytes(range(1, 255))),
        (bytes(range(0, 255)), b"\x01\xff" + bytes(range(1, 255))),
        (bytes(range(1, 256)), b"\xff" + bytes(range(1, 255)) + b"\x02\xff"),
        (bytes(range(2, 256)) + b"\x00", b"\xff" + bytes(range(2, 256)) + b"\x01\x01"),
        (bytes(range(3, 256)) + b"\x00\x01", b"\xfe" + bytes(range(3, 256)) + b"\x02\x01"),
    ],
)
def test_cobs_reference_vectors(raw: bytes, enc: bytes) -> None:
    assert cobs_encode(raw) == enc
    assert cobs_decode(enc) == raw


@given(st.binary(max_size=1200))
def test_cobs_round_trip(data: bytes) -> None:
    enc = cobs_encode(data)
    assert 0 not in enc
    assert len(enc) <= len(data) + 1 + len(data) // 254
    assert cobs_decode(enc) == data


@pytest.mark.parametrize("bad", [b"", b"\x00", b"\x05\x11\x22", b"\x02\x11\x03\x22"])
def test_cobs_decode_rejects(bad: bytes) -> None:
    with pytest.raises(CodecError):
        cobs_decode(bad)


def test_every_v1_frame_fits_the_fast_path() -> None:
    longest = max(
        len(encode(f)) - 1
        for f in (
            HelloAckFrame(0, 1, 0, "x" * 16, 1.0, 1.0),
            LimitsFrame(0, -1, -1, -1, -1, 0xFFFF, 0xFFFFFFFF, 0xFFFFFFFF, 0xFFFF),
            StatusFrame(0, (1 << 64) - 1, 0xFFFF, 255, 255, 0xFFFF, -1, 0xFFFF, 0xFFFF, 0xFFFF),
            SensorFrame(0, (1 << 64) - 1, -1, -1, -1, -1, -1, 0xFFFF, 0xFFFF),
        )
    )
    assert longest <= 42 < MAX_ENCODED_FRAME


# ---------------------------------------------------------------- round trips


@pytest.mark.parametrize(
    ("frame", "wire_hex"),
    [
        (HelloFrame(0, 1, 0x12345678), "02 01 01 02 01 07 78 56 34 12 0b 66 00"),
        (CommandFrame(2, 16384, 3, 2), "03 03 02 01 04 40 03 02 03 06 c8 00"),
        (
            SensorFrame(2, 1_000_000, 1000, -1000, 250, 0, 0, 3, 1),
            "03 83 02 04 40 42 0f 01 01 01 01 03 e8 03 01 06 18 fc ff ff fa"
            " 01 01 01 01 02 03 02 01 03 6a 36 00",
        ),
    ],
)
def test_documented_examples(frame: Frame, wire_hex: str) -> None:
    """The example bytes in docs/serial-protocol.md §9."""
    assert encode(frame).hex(" ") == wire_hex


@given(frames)
def test_round_trip_every_frame_type(frame: Frame) -> None:
    wire = encode(frame)
    assert wire.endswith(b"\x00") and 0 not in wire[:-1]
    assert _same(decode_payload(cobs_decode(wire[:-1])), frame)
    dec = Decoder()
    out = dec.feed(wire)
    assert len(out) == 1 and _same(out[0], frame)
    assert dec.errors == 0 and dec.pending == 0


@given(st.lists(frames, max_size=20), st.data())
def test_stream_in_arbitrary_chunks(fs: list[Frame], data: st.DataObject) -> None:
    wire = encode_many(fs)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(wire)), max_size=10)))
    dec = Decoder()
    out: list[Frame] = []
    prev = 0
    for c in [*cuts, len(wire)]:
        out += dec.feed(memoryview(wire)[prev:c])
        prev = c
    assert len(out) == len(fs) and all(_same(a, b) for a, b in zip(out, fs, strict=True))
    assert dec.errors == 0 and dec.frames == len(fs)


def test_frame_types_and_directions() -> None:
    assert {t.value < 0x80 for t in (FrameType.HELLO, FrameType.LIMITS, FrameType.COMMAND)} == {
        True
    }
    assert all(t.value >= 0x80 for t in (FrameType.HELLO_ACK, FrameType.STATUS, FrameType.SENSOR))
    assert encode_payload(SensorFrame(1, 2, 3, 4, 5))[0] == FrameType.SENSOR
    assert HelloFrame(0).protocol_version == PROTOCOL_VERSION


def test_encode_rejects_out_of_range_and_non_frames() -> None:
    with pytest.raises(ValueError):
        encode(CommandFrame(0, 40000))
    with pytest.raises(ValueError):
        encode(SensorFrame(70000, 0, 0, 0, 0))
    with pytest.raises(ValueError):
        encode(HelloAckFrame(0, 1, 0, "x" * 17, 1.0, 1.0))
    with pytest.raises(TypeError):
        encode((1, 2, 3))  # type: ignore[arg-type]


# ---------------------------------------------------------------- robustness


@given(st.lists(st.binary(max_size=600), max_size=8))
def test_garbage_never_raises(chunks: list[bytes]) -> None:
    dec = Decoder()
    for c in chunks:
        for f in dec.feed(c):
            assert isinstance(f, ALL_FRAME_TYPES)
    assert dec.pending <= MAX_ENCODED_FRAME
    # Every complete non-empty block is counted exactly once, as a frame or an error.
    blocks = [b for b in b"".join(chunks).split(b"\x00")[:-1] if b]
    assert dec.frames + dec.errors == len(blocks)


@given(st.lists(st.tuples(st.binary(max_size=300), frames), max_size=10))
def test_frames_survive_interleaved_garbage(items: list[tuple[bytes, Frame]]) -> None:
    """garbage 00 frame garbage 00 frame ...: every frame decodes, in order."""
    wire = b"".join(g + b"\x00" + encode(f) for g, f in items)
    out = Decoder().feed(wire)
    it = iter(out)
    for _, f in items:  # the frames are a subsequence of the output
        assert any(_same(o, f) for o in it)


@given(st.binary(max_size=2000), frames, st.integers(1, 64))
def test_resync_after_garbage(garbage: bytes, frame: Frame, chunk: int) -> None:
    """Garbage, then one delimiter, then a valid frame: that frame decodes."""
    wire = garbage + b"\x00" + encode(frame)
    dec = Decoder()
    out: list[Frame] = []
    for i in range(0, len(wire), chunk):
        out += dec.feed(wire[i : i + chunk])
    assert out and _same(out[-1], frame)
    assert dec.pending == 0


def test_oversize_is_counted_once_and_skipped() -> None:
    frame = SensorFrame(9, 1000, 1, 2, 3)
    dec = Decoder()
    out: list[Frame] = []
    wire = b"\x55" * 1000 + b"\x00" + encode(frame)
    for i in range(0, len(wire), 7):
        out += dec.feed(wire[i : i + 7])
    assert out == [frame]
    assert dec.oversize == 1 and dec.errors == 1
    # A complete oversize block in one feed is counted the same way.
    dec2 = Decoder()
    assert dec2.feed(wire) == [frame] and dec2.oversize == 1


def _flip(payload: bytes, bits: list[int]) -> bytes:
    b = bytearray(payload)
    for bit in bits:
        b[bit // 8] ^= 1 << (bit % 8)
    return bytes(b)


@given(frames, st.data())
def test_flipped_bits_are_caught_by_crc(frame: Frame, data: st.DataObject) -> None:
    """Any 1- or 2-bit error, or burst ≤ 16 bits, in type|seq|body|crc is rejected."""
    payload = encode_payload(frame)
    nbits = len(payload) * 8
    kind = data.draw(st.sampled_from(["one", "two", "burst"]))
    if kind == "one":
        bits = [data.draw(st.integers(0, nbits - 1))]
    elif kind == "two":
        bits = data.draw(st.lists(st.integers(0, nbits - 1), min_size=2, max_size=2, unique=True))
    else:
        start = data.draw(st.integers(0, nbits - 2))
        length = data.draw(st.integers(2, min(16, nbits - start)))
        inner = data.draw(st.lists(st.booleans(), min_size=length - 2, max_size=length - 2))
        bits = [start, *(start + 1 + i for i, b in enumerate(inner) if b), start + length - 1]
    bad = _flip(payload, bits)
    with pytest.raises(CodecError):
        decode_payload(bad)
    dec = Decoder()
    assert dec.feed(cobs_encode(bad) + b"\x00") == []
    assert dec.crc_errors == 1 and dec.errors == 1


@given(frames, st.data())
def test_truncated_frames_rejected(frame: Frame, data: st.DataObject) -> None:
    wire = encode(frame)
    keep = data.draw(st.integers(1, len(wire) - 2))  # drop ≥ 1 byte of the block
    dec = Decoder()
    assert dec.feed(wire[:keep] + b"\x00") == []
    assert dec.errors == 1
    # The next frame still decodes.
    assert dec.feed(encode(frame)) == [frame]
    payload = encode_payload(frame)
    with pytest.raises(CodecError):
        decode_payload(payload[: data.draw(st.integers(0, len(payload) - 1))])


def test_wrong_length_and_unknown_type_counted() -> None:
    body = bytes([FrameType.COMMAND, 1, 0, 0, 0, 0])  # one byte short
    body2 = bytes([0x7E, 1, 0])
    dec = Decoder()
    for b in (body, body2):
        crc = crc16_ccitt_false(b)
        assert dec.feed(cobs_encode(b + crc.to_bytes(2, "little")) + b"\x00") == []
    assert dec.framing_errors == 1 and dec.unknown_type == 1
    assert dec.stats()["unknown_type"] == 1


def test_idle_delimiters_are_not_errors() -> None:
    dec = Decoder()
    f = CommandFrame(1, 100)
    assert dec.feed(b"\x00\x00" + encode(f) + b"\x00\x00") == [f]
    assert dec.errors == 0


# ---------------------------------------------------------------- conversions


def test_sensor_to_sample() -> None:
    st_bits = StatusBits.RELAY_CLOSED | StatusBits.TORQUE_CHANNELS
    s = SensorFrame(5, 2_500_000, 1234, -99, -1500, 250, -125, int(st_bits), 4).to_sample()
    assert s == SensorSample(5, 2.5, 1234, -99, -1.5, st_bits, 0.25, -0.125)
    assert isinstance(s.status, StatusBits)
    no_torque = SensorFrame(5, 0, 0, 0, 0, 250, 250, 0, 0).to_sample(seq=70000)
    assert no_torque.torque_1_nm is None and no_torque.torque_2_nm is None
    assert no_torque.seq == 70000


@given(
    st.integers(0, 10**9),
    st.floats(0, 1e6),
    i32,
    i32,
    st.floats(-40, 40),
    st.one_of(st.none(), st.floats(-40, 40)),
)
def test_sensor_from_sample_quantises(
    seq: int, t: float, c1: int, c2: int, i_a: float, tq: float | None
) -> None:
    bits = StatusBits.BRIDGE_ENABLED | (StatusBits.TORQUE_CHANNELS if tq is not None else 0)
    sample = SensorSample(seq, t, c1, c2, i_a, bits, tq, tq)
    frame = SensorFrame.from_sample(sample, cmd_seq=seq + 1)
    back = decode_payload(cobs_decode(encode(frame)[:-1]))
    assert isinstance(back, SensorFrame)
    s2 = back.to_sample()
    assert s2.seq == seq % 65536 and back.cmd_seq == (seq + 1) % 65536
    assert (s2.counts_1, s2.counts_2) == (c1, c2)
    assert abs(s2.t_s - t) <= 1e-6
    assert abs(s2.loop_current_a - max(-32.768, min(32.767, i_a))) <= 0.0005 + 1e-12
    if tq is None:
        assert s2.torque_1_nm is None
    else:
        assert s2.torque_1_nm is not None
        assert abs(s2.torque_1_nm - max(-32.768, min(32.767, tq))) <= 0.0005 + 1e-12


@given(
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.booleans(),
    st.booleans(),
    u16,
)
def test_command_conversion(duty: float, bridge: bool, relay: bool, clear: bool, seq: int) -> None:
    cmd = Command(duty=duty, bridge_enabled=bridge, relay_closed=relay, clear_fault=clear)
    frame = CommandFrame.from_command(cmd, seq, sensor_seq=seq)
    wire = Decoder().feed(encode(frame))
    assert wire == [frame]
    back = frame.to_command()
    assert -1.0 <= back.duty <= 1.0
    assert back.relay_closed == relay and back.clear_fault == clear
    if math.isfinite(duty):
        assert back.bridge_enabled == bridge
        assert abs(back.duty - max(-1.0, min(1.0, duty))) <= 0.5 / DUTY_SCALE + 1e-12
    else:
        assert back.duty == 0.0 and not back.bridge_enabled


def test_command_flags() -> None:
    f = CommandFrame.from_command(Command(0.5, True, True, False), 3)
    assert f.flags == CommandFlags.BRIDGE_ENABLE | CommandFlags.RELAY_CLOSE
    assert f.duty == round(0.5 * DUTY_SCALE)
    assert (f.bridge_enabled, f.relay_closed, f.clear_fault) == (True, True, False)


def test_limits_from_si() -> None:
    f = LimitsFrame.from_si(
        1,
        position_limits_rad=((-0.1, math.pi / 2), (0.0, math.pi)),
        gear_ratios=(66.0, 50.0),
        current_limit_a=3.0,
        accel_limit_rad_s2=math.radians(500),
    )
    assert f.pos_max_1 == math.ceil(2048 * 66 / 4)
    assert f.pos_min_1 == math.floor(-0.1 * 2048 * 66 / (2 * math.pi))
    assert f.pos_max_2 == 2048 * 50 // 2
    assert f.current_limit_ma == 3000 and f.watchdog_ms == 5
    assert f.accel_limit_1 == round(500 / 360 * 2048 * 66)
    assert Decoder().feed(encode(f)) == [f]


# ---------------------------------------------------------------- sequences


@given(u16, st.lists(st.integers(1, 3000), max_size=200))
def test_sequence_gaps_with_wraparound(start: int, steps: list[int]) -> None:
    tr = SequenceTracker()
    assert tr.update(start) == 0
    seq = start
    for s in steps:
        seq = (seq + s) % 65536
        assert tr.update(seq) == s - 1
    assert tr.gaps == sum(1 for s in steps if s > 1)
    assert tr.lost == sum(s - 1 for s in steps)
    assert tr.extended == start + sum(steps)
    assert tr.last == seq and tr.received == len(steps) + 1


def test_sequence_duplicates_and_stale() -> None:
    tr = SequenceTracker()
    for s in (65534, 65535, 0, 1):
        assert tr.update(s) == 0
    assert tr.gaps == 0 and tr.extended == 65537
    assert tr.update(1) == -1 and tr.duplicates == 1
    assert tr.update(65535) == -1 and tr.stale == 1
    assert tr.update(5) == 3 and tr.lost == 3 and tr.last == 5
    tr.reset()
    assert tr.last is None and tr.update(100) == 0 and tr.extended == 100


@given(st.integers(2, 300), st.integers(0, 10_000), st.lists(st.integers(1, 100), max_size=50))
def test_sequence_small_modulus(mod: int, start: int, steps: list[int]) -> None:
    tr = SequenceTracker(modulus=mod)
    tr.update(start % mod)
    seq = start % mod
    for s in steps:
        s = min(s, mod // 2)  # larger jumps are indistinguishable from stale frames
        seq = (seq + s) % mod
        assert tr.update(seq) == s - 1


@settings(max_examples=30)
@given(st.lists(sensor, min_size=1, max_size=50))
def test_tracker_over_decoded_stream(fs: list[SensorFrame]) -> None:
    dec = Decoder()
    out = dec.feed(encode_many(fs))
    tr = SequenceTracker()
    for f in out:
        tr.update(f.seq)
    assert tr.received == len(fs)
