"""gateway.lsl's publisher against a stand-in for pylsl (no liblsl, no network):
what it pushes, stamped how; and the LSL settings. The real library is read back
in test_lsl.py."""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
import pytest

from gateway.loop.ring import TickRecord, TickRing
from gateway.lsl import LslPublisher, mocap_channels
from gateway.rig.base import StatusBits
from gateway.settings import GatewaySettings
from tests.support.waiting import eventually

OFFSET_S = 1000.0  # the stand-in's local_clock runs this far ahead of perf_counter


class _Node:
    def __init__(self) -> None:
        self.values: dict[str, str] = {}
        self.children: list[tuple[str, _Node]] = []

    def append_child_value(self, name: str, value: str) -> _Node:
        self.values[name] = value
        return self

    def append_child(self, name: str) -> _Node:
        child = _Node()
        self.children.append((name, child))
        return child


class _Info:
    def __init__(self, name: str, type_: str, count: int, rate: float, fmt: Any, sid: str) -> None:
        self.name, self.type, self.count, self.rate, self.source_id = name, type_, count, rate, sid
        self._desc = _Node()

    def desc(self) -> _Node:
        return self._desc


class _Outlet:
    def __init__(self, info: _Info, **_: Any) -> None:
        self.info = info
        self.chunks: list[tuple[np.ndarray, list[float]]] = []
        self.samples: list[tuple[list[str], float]] = []
        FakeLsl.outlets.append(self)

    def push_chunk(self, data: np.ndarray, stamps: list[float]) -> None:
        assert len(stamps) == len(data)
        self.chunks.append((np.array(data), list(stamps)))

    def push_sample(self, sample: list[str], stamp: float) -> None:
        self.samples.append((sample, stamp))


class FakeLsl:
    outlets: ClassVar[list[_Outlet]] = []
    StreamInfo = _Info
    StreamOutlet = _Outlet
    cf_double64 = "double64"
    cf_string = "string"
    IRREGULAR_RATE = 0.0

    @staticmethod
    def local_clock() -> float:
        import time

        return time.perf_counter() + OFFSET_S


def _row(tick: int, status: int = 0) -> TickRecord:
    nan = math.nan
    return TickRecord(
        tick=tick, t_s=tick * 1e-3, theta_1_rad=math.radians(10.0), theta_2_rad=0.0,
        omega_1_rad_s=math.radians(20.0), omega_2_rad_s=0.0, accel_1_rad_s2=0.0,
        accel_2_rad_s2=0.0, current_a=0.0, duty=0.0, e_sup_v=0.0, torque_1_nm=0.5,
        torque_2_nm=-0.5, theta_ref_rad=nan, omega_ref_rad_s=nan, theta_upper_rad=nan,
        theta_lower_rad=nan, master=1, fault_code=0, status=status, flags=0,
        lateness_s=0.0, host_t_s=50.0 + tick * 1e-3,
    )  # fmt: skip


def _publisher(ring: TickRing) -> LslPublisher:
    FakeLsl.outlets = []
    return LslPublisher(ring, 1e-3, rig_name="r1", period_s=0.002, load=lambda: FakeLsl)


def test_samples_carry_their_tick_acquisition_time_on_local_clock() -> None:
    ring = TickRing(256)
    ring.write(_row(0, int(StatusBits.TORQUE_CHANNELS)))
    lsl = _publisher(ring)
    lsl.start()
    try:
        assert lsl.ready.wait(10)
        assert abs(lsl.clock_offset_s - OFFSET_S) < 1e-3
        for k in range(1, 40):
            ring.write(_row(k, int(StatusBits.TORQUE_CHANNELS)))
        mocap = FakeLsl.outlets[0]
        eventually(lambda: sum(len(c[0]) for c in mocap.chunks) >= 40, "40 samples pushed")
    finally:
        lsl.close()
    data = np.concatenate([c[0] for c in mocap.chunks])
    stamps = np.concatenate([c[1] for c in mocap.chunks])
    labels = [c.label for c in lsl.channels]
    assert lsl.channels == mocap_channels(torques=True) and "torque_1" in labels
    assert mocap.info.count == len(labels) and mocap.info.rate == 1000.0
    ticks = data[:, labels.index("tick")].astype(int)
    assert list(ticks) == list(range(40))
    # Stamp = host_t_s + offset: the acquisition time, not when it was pushed.
    np.testing.assert_allclose(stamps, 50.0 + ticks * 1e-3 + lsl.clock_offset_s, atol=1e-9)
    np.testing.assert_allclose(data[:, labels.index("theta_1")], 10.0)  # degrees
    np.testing.assert_allclose(data[:, labels.index("omega_1")], 20.0)  # °/s
    np.testing.assert_allclose(data[:, labels.index("torque_2")], -0.5)  # N·m


def test_no_torque_channels_without_transducers() -> None:
    ring = TickRing(64)
    ring.write(_row(0, status=0))
    lsl = _publisher(ring)
    lsl.start()
    try:
        assert lsl.ready.wait(10)
    finally:
        lsl.close()
    assert "torque_1" not in [c.label for c in lsl.channels]


def test_a_marker_waits_for_its_tick_and_keeps_the_order() -> None:
    ring = TickRing(64)
    ring.write(_row(0))
    lsl = _publisher(ring)
    lsl.start()
    try:
        assert lsl.ready.wait(10)
        markers = FakeLsl.outlets[1]
        assert markers.info.type == "Markers" and markers.info.source_id == "duet:r1:markers"
        lsl.marker({"event": "beep", "message": "start"}, 5)  # tick 5 is not read yet
        lsl.marker({"event": "task_start", "attempt": 1, "passed": None}, 5)
        for k in range(1, 5):
            ring.write(_row(k))
        eventually(lambda: lsl.samples_pushed >= 5, "ticks 0-4 pushed")
        assert markers.samples == []  # its tick's row does not exist: no stamp yet
        ring.write(_row(5))
        eventually(lambda: len(markers.samples) == 2, "both markers")
    finally:
        lsl.close()
    (first, t1), (second, t2) = markers.samples
    assert first == ['{"event":"beep","message":"start","tick":5}']
    assert second == ['{"event":"task_start","attempt":1,"tick":5}']  # None left out
    assert t1 == t2 == _row(5).host_t_s + lsl.clock_offset_s


@pytest.mark.parametrize(
    ("env", "field"),
    [
        ({"DUET_LSL": "maybe"}, "lsl"),
        ({"DUET_LSL_SUBJECT_CODE": "Jane Doe"}, "lsl_subject_code"),
        ({"DUET_LSL_RIG_NAME": "lab rig"}, "lsl_rig_name"),
    ],
)
def test_bad_lsl_settings_name_the_field(
    env: dict[str, str], field: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    from pydantic import ValidationError

    for k, v in env.items():
        monkeypatch.setenv(k, v)
    with pytest.raises(ValidationError) as err:
        GatewaySettings(_env_file=None)
    assert field in str(err.value)


def test_lsl_is_off_by_default_and_on_with_the_setting(monkeypatch: pytest.MonkeyPatch) -> None:
    assert GatewaySettings(_env_file=None).lsl is False
    monkeypatch.setenv("DUET_LSL", "on")
    assert GatewaySettings(_env_file=None).lsl is True
