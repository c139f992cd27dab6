"""Serial codec throughput (pure Python). Prints one JSON object.

Measures the host's hot path at realistic granularity: one ``encode()`` per
frame and one ``Decoder.feed()`` per frame (a serial read returns about one
frame per tick), with 1 kHz sensor frames (the longest frame sent every tick).
Best of several repeats, because the development VMs are noisy.

    .venv/bin/python bench/bench_codec.py [--frames N] [--repeats R]
"""

from __future__ import annotations

import argparse
import json
import platform
import time

from gateway.rig.serial.codec import (
    CommandFrame,
    Decoder,
    Frame,
    SensorFrame,
    encode,
)
from gateway.stream.messages import encode_samples

GOAL_FRAMES_PER_S = 100_000


def _frames(n: int) -> list[Frame]:
    # Values that change each tick, like a real stream (zero bytes vary, so
    # COBS does real work).
    return [
        SensorFrame(
            i % 65536,
            1_000_000 + 1000 * i,
            (i * 37) % 200_000 - 100_000,
            -((i * 53) % 200_000) + 100_000,
            (i * 7) % 6000 - 3000,
            (i * 11) % 4000 - 2000,
            (i * 13) % 4000 - 2000,
            0b1000011,
            (i - 1) % 65536,
        )
        for i in range(n)
    ]


def _best(fn: object, repeats: int) -> float:
    assert callable(fn)
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=100_000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    n: int = args.frames
    frames = _frames(n)
    wires = [encode(f) for f in frames]
    commands: list[Frame] = [
        CommandFrame(i % 65536, (i * 97) % 60000 - 30000, 3, i % 65536) for i in range(n)
    ]

    def enc() -> None:
        for f in frames:
            encode(f)

    def dec() -> None:
        d = Decoder()
        feed = d.feed
        for w in wires:
            feed(w)
        assert d.frames == n and d.errors == 0

    def rt() -> None:
        d = Decoder()
        feed = d.feed
        for f in frames:
            feed(encode(f))
        assert d.frames == n

    def rt_cmd() -> None:
        d = Decoder()
        feed = d.feed
        for f in commands:
            feed(encode(f))
        assert d.frames == n

    blob = b"".join(wires)

    def dec_bulk() -> None:
        d = Decoder()
        assert len(d.feed(blob)) == n

    # Websocket samples batch (50 Hz → 20 samples × 9 channels), for scale.
    batch = [[0.001 * i + 0.1 * k for i in range(20)] for k in range(9)]

    def ws_batches() -> None:
        for i in range(1000):
            b = batch
            encode_samples(i, b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7], b[8])

    t_enc = _best(enc, args.repeats)
    t_dec = _best(dec, args.repeats)
    t_rt = _best(rt, args.repeats)
    t_rt_cmd = _best(rt_cmd, args.repeats)
    t_bulk = _best(dec_bulk, args.repeats)
    t_ws = _best(ws_batches, args.repeats)
    print(
        json.dumps(
            {
                "encode_frames_per_s": round(n / t_enc),
                "decode_frames_per_s": round(n / t_dec),
                "roundtrip_frames_per_s": round(n / t_rt),
                "goal_frames_per_s": GOAL_FRAMES_PER_S,
                "frame": "sensor (33 bytes on the wire)",
                "command_roundtrip_frames_per_s": round(n / t_rt_cmd),
                "decode_bulk_frames_per_s": round(n / t_bulk),
                "ws_samples_batch20_us": round(t_ws / 1000 * 1e6, 1),
                "frames": n,
                "repeats": args.repeats,
                "python": platform.python_version(),
            }
        )
    )


if __name__ == "__main__":
    main()
