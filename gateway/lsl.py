"""Lab Streaming Layer outlets: the rig's state at 1 kHz and the protocol's events
(issue 17 item 1; docs/interoperability.md "Lab Streaming Layer").

Two outlets, made by pylsl (which bundles liblsl):

* ``MoCap`` — regular rate 1 / dt (1 kHz), double64, one sample per tick: the
  tick counter, both handles' angles (degrees) and velocities (°/s), the
  reference and its band (degrees, °/s), the torques when the rig has
  transducers (N·m), the master side, the fault code and the flags. Each
  channel's label, unit and type are in the stream description, with the rig's
  name, the subject code and the session.
* ``Markers`` — irregular rate, one string channel: each protocol event
  (task start/end with phase, task and attempt, beeps, pauses, faults, scores,
  resets) as one line of JSON, exactly the websocket's event with the tick
  added.

Both are stamped with the acquisition time of their tick (the ring's
``host_t_s``, ``time.perf_counter``) mapped onto ``pylsl.local_clock`` by an
offset measured at start (both read CLOCK_MONOTONIC on Linux, so it is ~0),
never with the push time: a recorder (LabRecorder) aligns them with EEG to the
tick, whatever the push latency.

Nothing here runs on the tick thread. One daemon thread ("lsl") creates the
outlets (pylsl's import and the first outlet take about a second), then every
``period_s`` copies the new rows out of the engine's :class:`TickRing` (the same
lock-free read the websocket uses) and pushes them as one chunk. Markers come
from the asyncio thread through a deque and wait until their tick's row is in
the ring, so their stamp is that tick's. If liblsl cannot start, the thread logs
one warning and ends: the gateway runs on without LSL.
"""

from __future__ import annotations

import json
import logging
import math
import socket
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from gateway.loop.ring import TickRing
from gateway.rig.base import StatusBits

__all__ = [
    "MARKER_STREAM_TYPE",
    "MOCAP_STREAM_TYPE",
    "Channel",
    "LslPublisher",
    "mocap_channels",
    "source_id",
]

log = logging.getLogger("gateway.lsl")

MOCAP_STREAM_TYPE = "MoCap"
MARKER_STREAM_TYPE = "Markers"


@dataclass(frozen=True)
class Channel:
    """One MoCap channel: which ring column, how it is scaled, and its metadata."""

    label: str
    column: str
    unit: str
    type: str
    scale: float = 1.0  # SI → the unit at the edge (rad → deg)


_DEG = 180.0 / math.pi

_BASE: tuple[Channel, ...] = (
    Channel("tick", "tick", "count", "Counter"),
    Channel("theta_1", "theta_1_rad", "deg", "JointAngle", _DEG),
    Channel("theta_2", "theta_2_rad", "deg", "JointAngle", _DEG),
    Channel("omega_1", "omega_1_rad_s", "deg/s", "AngularVelocity", _DEG),
    Channel("omega_2", "omega_2_rad_s", "deg/s", "AngularVelocity", _DEG),
    Channel("theta_ref", "theta_ref_rad", "deg", "ReferenceAngle", _DEG),
    Channel("omega_ref", "omega_ref_rad_s", "deg/s", "ReferenceVelocity", _DEG),
    Channel("band_upper", "theta_upper_rad", "deg", "BandUpper", _DEG),
    Channel("band_lower", "theta_lower_rad", "deg", "BandLower", _DEG),
)
_TORQUES: tuple[Channel, ...] = (
    Channel("torque_1", "torque_1_nm", "N.m", "Torque"),
    Channel("torque_2", "torque_2_nm", "N.m", "Torque"),
)
_STATUS: tuple[Channel, ...] = (
    Channel("master", "master", "side", "Status"),
    Channel("fault_code", "fault_code", "code", "Status"),
    Channel("flags", "flags", "bits", "Status"),
)


def mocap_channels(torques: bool) -> tuple[Channel, ...]:
    """The MoCap stream's channels; torque channels only for a rig that has them."""
    return _BASE + (_TORQUES if torques else ()) + _STATUS


def source_id(rig_name: str, stream: str) -> str:
    """Stable per rig and stream, so a recorder re-attaches after a gateway restart."""
    return f"duet:{rig_name}:{stream}"


def default_rig_name(rig_spec: str) -> str:
    """``HOST:sim`` or ``HOST:serial:/dev/ttyACM0``: the same rig gets the same name."""
    return f"{socket.gethostname()}:{rig_spec}"


def _clock_offset(local_clock: Callable[[], float]) -> tuple[float, float]:
    """``local_clock() − perf_counter()`` (s) and its uncertainty: the tightest of
    several bracketed reads."""
    best = (0.0, math.inf)
    for _ in range(32):
        a = time.perf_counter()
        lsl = local_clock()
        b = time.perf_counter()
        if b - a < best[1]:
            best = (lsl - (a + b) / 2.0, b - a)
    return best


def _load_pylsl() -> Any:
    import pylsl  # bundled liblsl is loaded here; raises if it cannot be

    return pylsl


class LslPublisher:
    """Publish ``ring``'s rows and the protocol's events as LSL streams.

    ``start()`` returns at once; the outlets appear when the thread has made
    them (:attr:`ready`), or never (:attr:`error` says why, logged once).
    """

    def __init__(
        self,
        ring: TickRing,
        dt_s: float,
        *,
        rig_name: str,
        subject_code: str = "",
        session: str = "",
        period_s: float = 0.010,
        load: Callable[[], Any] = _load_pylsl,
    ) -> None:
        self.ring = ring
        self.dt_s = dt_s
        self.rig_name = rig_name
        self.subject_code = subject_code
        self.session = session
        self.period_s = period_s
        self._load = load
        self._local_clock: Callable[[], float] = time.perf_counter
        self._markers: deque[tuple[int, str]] = deque(maxlen=10_000)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.ready = threading.Event()
        self.error: str | None = None
        #: local_clock − perf_counter (s) and the width of the read that measured it.
        self.clock_offset_s = 0.0
        self.clock_offset_uncertainty_s = math.inf
        self.channels: tuple[Channel, ...] = ()
        #: Set: rows are skipped, not pushed (bench/bench_lsl.py compares on and off
        #: in alternating blocks of one run).
        self.paused = False
        #: For each chunk: local_clock at its push − the stamp of its oldest row (s),
        #: what stamping with the push time would have been off by.
        self.push_delays_s: deque[float] = deque(maxlen=100_000)
        self.samples_pushed = 0
        self.markers_pushed = 0
        self.dropped = 0

    # ------------------------------------------------------------ any thread
    def start(self) -> None:
        self._thread = threading.Thread(target=self._main, name="lsl", daemon=True)
        self._thread.start()

    def close(self, timeout_s: float = 2.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
            self._thread = None

    def marker(self, event: Mapping[str, Any], tick: int) -> None:
        """Queue one event (a websocket message's fields) stamped with ``tick``'s
        acquisition time. Never blocks; dropped silently when LSL is off."""
        if self.error is not None:
            return
        fields = {k: v for k, v in event.items() if v is not None}
        fields["tick"] = tick
        self._markers.append((tick, json.dumps(fields, separators=(",", ":"), default=str)))

    # ------------------------------------------------------------ lsl thread
    def _main(self) -> None:
        try:
            lsl = self._load()
            first = self._wait_first_row()
            if first is None:
                return
            torques = bool(int(self.ring.arrays["status"][first]) & StatusBits.TORQUE_CHANNELS)
            self.channels = mocap_channels(torques)
            self.clock_offset_s, self.clock_offset_uncertainty_s = _clock_offset(lsl.local_clock)
            mocap = lsl.StreamOutlet(self._mocap_info(lsl), chunk_size=0, max_buffered=360)
            markers = lsl.StreamOutlet(self._marker_info(lsl), chunk_size=0, max_buffered=360)
        except Exception as exc:  # liblsl missing, no network stack, ...
            self.error = f"{type(exc).__name__}: {exc}"
            log.warning(
                "Lab Streaming Layer is on (DUET_LSL / --lsl) but liblsl cannot start (%s): "
                "the gateway runs on without LSL outlets",
                self.error,
            )
            self._markers.clear()
            return
        log.info(
            "LSL outlets up: %s (%d channels at %g Hz) and %s; clock offset %.1f µs ± %.1f µs",
            source_id(self.rig_name, "mocap"),
            len(self.channels),
            1.0 / self.dt_s,
            source_id(self.rig_name, "markers"),
            self.clock_offset_s * 1e6,
            self.clock_offset_uncertainty_s * 1e6,
        )
        self.ready.set()
        cursor = max(0, self.ring.count - 1)
        pending: list[tuple[int, str]] = []
        try:
            while True:
                stopping = self._stop.wait(self.period_s)
                cursor = self._push_samples(mocap, cursor)
                pending = self._push_markers(markers, pending, flush=stopping)
                if stopping:
                    return
        except Exception:  # pragma: no cover - never take the gateway down
            log.exception("LSL publishing stopped")

    def _wait_first_row(self) -> int | None:
        while self.ring.count == 0:
            if self._stop.wait(self.period_s):
                return None
        return (self.ring.count - 1) % self.ring.capacity

    def _describe(self, info: Any) -> Any:
        desc = info.desc()
        desc.append_child_value("manufacturer", "Duet")
        desc.append_child_value("rig", self.rig_name)
        desc.append_child_value("subject", self.subject_code)
        desc.append_child_value("session", self.session)
        return desc

    def _mocap_info(self, lsl: Any) -> Any:
        info = lsl.StreamInfo(
            "Duet rig",
            MOCAP_STREAM_TYPE,
            len(self.channels),
            1.0 / self.dt_s,
            lsl.cf_double64,
            source_id(self.rig_name, "mocap"),
        )
        desc = self._describe(info)
        chans = desc.append_child("channels")
        for ch in self.channels:
            node = chans.append_child("channel")
            node.append_child_value("label", ch.label)
            node.append_child_value("unit", ch.unit)
            node.append_child_value("type", ch.type)
        desc.append_child("acquisition").append_child_value(
            "timestamps", "tick acquisition time (host CLOCK_MONOTONIC) on local_clock"
        )
        return info

    def _marker_info(self, lsl: Any) -> Any:
        info = lsl.StreamInfo(
            "Duet events",
            MARKER_STREAM_TYPE,
            1,
            lsl.IRREGULAR_RATE,
            lsl.cf_string,
            source_id(self.rig_name, "markers"),
        )
        self._describe(info).append_child_value("format", "JSON: the websocket event + tick")
        return info

    def _push_samples(self, outlet: Any, cursor: int) -> int:
        if self.paused:
            return self.ring.count
        chunk = self.ring.read_since(cursor)
        n = len(chunk)
        self.dropped += chunk.dropped
        if n == 0:
            return chunk.stop
        cols = chunk.columns
        data = np.empty((n, len(self.channels)), dtype=np.float64)
        for i, ch in enumerate(self.channels):
            col = cols[ch.column]
            data[:, i] = col * ch.scale if ch.scale != 1.0 else col
        stamps = cols["host_t_s"] + self.clock_offset_s
        outlet.push_chunk(data, stamps.tolist())
        self.push_delays_s.append(self._local_clock() - float(stamps[0]))
        self.samples_pushed += n
        return chunk.stop

    def _tick_time(self, tick: int) -> float | None:
        """``tick``'s acquisition time on local_clock, or None while it is not written."""
        ring = self.ring
        count = ring.count
        if tick >= count:
            return None
        oldest = count - ring.capacity + 1
        if tick < oldest:  # overwritten: extrapolate from the oldest row kept
            tick_t = ring.arrays["host_t_s"][oldest % ring.capacity] - (oldest - tick) * self.dt_s
        else:
            tick_t = ring.arrays["host_t_s"][tick % ring.capacity]
        return float(tick_t) + self.clock_offset_s

    def _push_markers(
        self, outlet: Any, pending: list[tuple[int, str]], *, flush: bool
    ) -> list[tuple[int, str]]:
        queue = self._markers
        while queue:
            pending.append(queue.popleft())
        waiting: list[tuple[int, str]] = []
        for tick, text in pending:
            stamp = self._tick_time(tick)
            if stamp is None and flush:  # the loop stopped first: the tick's due time
                last = self.ring.count - 1
                base = self._tick_time(last) if last >= 0 else None
                stamp = (base or 0.0) + (tick - last) * self.dt_s
            if stamp is None or waiting:  # keep the events in order
                waiting.append((tick, text))
                continue
            outlet.push_sample([text], stamp)
            self.markers_pushed += 1
        return waiting
