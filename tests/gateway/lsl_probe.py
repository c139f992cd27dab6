"""Both sides of the LSL test, run inside an isolated network namespace.

``tests/gateway/test_lsl.py`` starts this as ``unshare -n … python -m
tests.gateway.lsl_probe OUTDIR`` with ``LSLAPICFG`` pointing at a config that keeps
discovery on the machine. It runs a simulated gateway with LSL on, drives a short
protocol over the websocket (task start/end, beeps, score), an e-stop and a
reset, reads both streams with pylsl inlets, and prints one JSON object of what
it saw; the test asserts on it. Not a test module itself (no ``test_`` prefix).
"""

from __future__ import annotations

import asyncio
import json
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pylsl
from pylsl.util import LostError
from websockets.asyncio.client import connect

from gateway.app import AppOptions, GatewayApp
from gateway.lsl import source_id
from gateway.settings import GatewaySettings
from training.protocol import get_template

RIG_NAME = "probe-rig"
#: Samples are read for at least this long (the rate is judged over it).
WINDOW_S = 10.0


def _spec() -> dict[str, Any]:
    spec = get_template("quick-demo")
    phase = spec.phases[0].model_copy(update={"rest_s": 0.5})
    out = spec.model_copy(update={"phases": [phase]}).model_dump(mode="json")
    out["phases"][0]["tasks"] = out["phases"][0]["tasks"][:1]
    for task in out["phases"][0]["tasks"]:
        task.update(duration_s=9.0, peaks_deg=[10.0, 15.0], speed_dps=20.0)
    return out


def _stream(source: str) -> pylsl.StreamInlet:
    found = pylsl.resolve_byprop("source_id", source, timeout=15.0)
    if not found:
        raise SystemExit(f"no LSL stream with source_id {source!r} resolved in 15 s")
    inlet = pylsl.StreamInlet(found[0], max_buflen=60, recover=False)
    inlet.open_stream(timeout=10.0)
    return inlet


def _describe(inlet: pylsl.StreamInlet) -> dict[str, Any]:
    info = inlet.info(timeout=10.0)
    desc = info.desc()
    chans = []
    ch = desc.child("channels").child("channel")
    while not ch.empty():
        chans.append(
            {k: ch.child_value(k) for k in ("label", "unit", "type")},
        )
        ch = ch.next_sibling("channel")
    return {
        "name": info.name(),
        "type": info.type(),
        "channel_count": info.channel_count(),
        "nominal_srate": info.nominal_srate(),
        "channel_format": info.channel_format(),
        "source_id": info.source_id(),
        "rig": desc.child_value("rig"),
        "subject": desc.child_value("subject"),
        "session": desc.child_value("session"),
        "channels": chans,
    }


class Reader(threading.Thread):
    """Pulls a stream until told to stop (its own thread: pylsl blocks)."""

    def __init__(self, inlet: pylsl.StreamInlet) -> None:
        super().__init__(daemon=True)
        self.inlet = inlet
        self.samples: list[Any] = []
        self.stamps: list[float] = []
        self.halt = threading.Event()

    def run(self) -> None:
        while not self.halt.is_set():
            try:
                data, stamps = self.inlet.pull_chunk(timeout=0.2, max_samples=4096)
            except LostError:  # the gateway stopped
                return
            self.samples.extend(data)
            self.stamps.extend(stamps)


async def main(outdir: Path) -> dict[str, Any]:
    settings = GatewaySettings.standalone(outdir / "outbox").model_copy(
        update={"lsl_rig_name": RIG_NAME, "lsl_subject_code": "S-0042", "lsl_session": "ses-01"}
    )
    app = GatewayApp(settings, AppOptions(port=0, countdown_s=0.5, lsl=True))
    await app.start()
    try:
        assert app.lsl is not None
        inlets = await asyncio.gather(
            asyncio.to_thread(_stream, source_id(RIG_NAME, "mocap")),
            asyncio.to_thread(_stream, source_id(RIG_NAME, "markers")),
        )
        mocap, markers = Reader(inlets[0]), Reader(inlets[1])
        meta = {"mocap": _describe(inlets[0]), "markers": _describe(inlets[1])}
        mocap.start()
        markers.start()
        skips: list[tuple[float, int]] = []

        async def watch_skips() -> None:  # the loop's own skipped releases, on LSL's clock
            while True:
                skips.append((pylsl.local_clock(), app.engine.stats.skipped))
                await asyncio.sleep(0.05)

        watcher = asyncio.create_task(watch_skips())
        began = time.monotonic()
        events: list[dict[str, Any]] = []
        async with connect(f"ws://127.0.0.1:{app.port}/ws", max_size=None) as ws:

            async def until(pred: Any, limit_s: float = 60.0) -> dict[str, Any]:
                async with asyncio.timeout(limit_s):
                    while True:
                        msg = json.loads(await ws.recv())
                        if msg["type"] in ("event", "fault"):
                            events.append(msg)
                        if msg["type"] == "error":
                            raise SystemExit(f"the gateway refused a command: {msg}")
                        if pred(msg):
                            return msg

            await ws.send(json.dumps({"type": "start_protocol", "spec": _spec()}))
            await until(lambda m: m["type"] == "event" and m["event"] == "protocol_end")
            await ws.send(json.dumps({"type": "estop"}))
            await until(lambda m: m["type"] == "fault")
            await asyncio.sleep(0.3)  # the supervisor refuses a reset right after a fault
            await ws.send(json.dumps({"type": "reset", "confirm": True}))
            await until(lambda m: m["type"] == "event" and m["event"] == "reset")
            while time.monotonic() - began < WINDOW_S + 1.0:
                try:
                    async with asyncio.timeout(0.2):
                        msg = json.loads(await ws.recv())
                except TimeoutError:
                    continue
                if msg["type"] in ("event", "fault"):
                    events.append(msg)
        await asyncio.sleep(0.5)  # the last markers' push period
        watcher.cancel()
        mocap.halt.set()
        markers.halt.set()
        await asyncio.to_thread(mocap.join, 5)
        await asyncio.to_thread(markers.join, 5)
        labels = [c["label"] for c in meta["mocap"]["channels"]]
        tick_col = labels.index("tick")
        ticks = [int(s[tick_col]) for s in mocap.samples]
        return {
            "meta": meta,
            "clock_offset_s": app.lsl.clock_offset_s,
            "clock_offset_uncertainty_s": app.lsl.clock_offset_uncertainty_s,
            "mocap_ticks": ticks,
            "mocap_stamps": mocap.stamps,
            "mocap_first": mocap.samples[0] if mocap.samples else None,
            "markers": [json.loads(s[0]) for s in markers.samples],
            "marker_stamps": markers.stamps,
            "ws_events": events,
            "dt_s": app.engine.dt_s,
            "engine_skips": skips,
            "lsl_error": app.lsl.error,
        }
    finally:
        await app.stop()


if __name__ == "__main__":
    result = asyncio.run(main(Path(sys.argv[1])))
    print(json.dumps(result))
