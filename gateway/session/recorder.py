"""Task recorder: copies one task's 1 kHz rows out of the tick ring (asyncio side).

The RT thread never waits for it: the recorder reads the ring with its own
cursor (gateway.loop.ring) and keeps the rows of the running task. Rows the
ring overwrote before the recorder got to them are counted, never invented.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gateway.loop.ring import FLAG_TASK, RingChunk, TickRing

__all__ = ["RecordedTask", "TaskRecorder", "placeholder_channels", "ring_to_channels"]


@dataclass
class RecordedTask:
    columns: dict[str, np.ndarray]
    dropped_rows: int
    first_tick: int | None

    @property
    def n_samples(self) -> int:
        return len(self.columns.get("t_s", ()))


@dataclass
class TaskRecorder:
    ring: TickRing
    dt_s: float = 1e-3
    cursor: int = 0
    _chunks: list[dict[str, np.ndarray]] = field(default_factory=list)
    _active: bool = False
    _start_tick: int = 0
    _dropped: int = 0
    _journaled: int = 0

    def poll(self) -> int:
        """Read every new row; keep those of the running task. Returns rows read."""
        chunk = self.ring.read_since(self.cursor)
        self.cursor = chunk.stop
        if self._active:
            self._keep(chunk)
        return len(chunk)

    def begin(self, start_tick: int) -> None:
        """Start keeping task rows from ``start_tick`` on (rows before it are skipped)."""
        self.poll()  # drop everything before the task
        self._chunks.clear()
        self._journaled = 0
        self._dropped = 0
        self._start_tick = start_tick
        self._active = True

    def first_row(self) -> dict[str, float] | None:
        """tick and t_s of the task's first recorded row, once one exists."""
        if not self._chunks:
            return None
        first = self._chunks[0]
        return {"tick": float(first["tick"][0]), "t_s": float(first["t_s"][0])}

    def take_new(self) -> dict[str, np.ndarray]:
        """Rows kept since the last call (for the in-flight journal)."""
        fresh = self._chunks[self._journaled :]
        self._journaled = len(self._chunks)
        if not fresh:
            return {}
        return {k: np.concatenate([c[k] for c in fresh]) for k in fresh[0]}

    def finish(self, end_tick: int | None = None) -> RecordedTask:
        """Stop recording; rows with tick < end_tick (or all seen so far) make the task."""
        self.poll()
        self._active = False
        if not self._chunks:
            return RecordedTask(columns={}, dropped_rows=self._dropped, first_tick=None)
        cols = {k: np.concatenate([c[k] for c in self._chunks]) for k in self._chunks[0]}
        self._chunks.clear()
        if end_tick is not None:
            keep = cols["tick"] < end_tick
            cols = {k: v[keep] for k, v in cols.items()}
        first = int(cols["tick"][0]) if len(cols["tick"]) else None
        return RecordedTask(columns=cols, dropped_rows=self._dropped, first_tick=first)

    def _keep(self, chunk: RingChunk) -> None:
        if chunk.dropped:
            self._dropped += chunk.dropped
        if not len(chunk):
            return
        c = chunk.columns
        mask = (c["tick"] >= self._start_tick) & ((c["flags"] & FLAG_TASK) != 0)
        if mask.any():
            self._chunks.append({k: v[mask] for k, v in c.items()})


def ring_to_channels(recorded: RecordedTask, dt_s: float = 1e-3) -> dict[str, np.ndarray]:
    """Ring columns → the recording channels of contracts.recording (SI)."""
    c = recorded.columns
    if not c:
        return {}
    ticks = c["tick"].astype(np.float64)
    return {
        # Time since task start by tick count: exact 1 ms steps, no clock jitter.
        "t_s": (ticks - ticks[0]) * dt_s,
        "theta_ref_rad": c["theta_ref_rad"],
        "omega_ref_rad_s": c["omega_ref_rad_s"],
        "theta_upper_rad": c["theta_upper_rad"],
        "theta_lower_rad": c["theta_lower_rad"],
        "theta_1_rad": c["theta_1_rad"],
        "theta_2_rad": c["theta_2_rad"],
        "omega_1_rad_s": c["omega_1_rad_s"],
        "omega_2_rad_s": c["omega_2_rad_s"],
        "loop_current_a": c["current_a"],
        "duty": c["duty"],
        "e_sup_v": c["e_sup_v"],
        "torque_1_nm": c["torque_1_nm"],
        "torque_2_nm": c["torque_2_nm"],
        "master_side": c["master"].astype(np.float64),
        "fault_bits": c["fault_code"].astype(np.float64),
        "lateness_s": c["lateness_s"],
    }


def placeholder_channels() -> dict[str, np.ndarray]:
    """One all-zero sample: an attempt cut short before its first tick is still recorded."""
    names = (
        "t_s",
        "theta_ref_rad",
        "omega_ref_rad_s",
        "theta_upper_rad",
        "theta_lower_rad",
        "theta_1_rad",
        "theta_2_rad",
        "omega_1_rad_s",
        "omega_2_rad_s",
        "loop_current_a",
        "duty",
        "e_sup_v",
        "master_side",
        "fault_bits",
        "lateness_s",
    )
    return {name: np.zeros(1) for name in names}
