"""SafetySupervisor: every SPEC §3 limit trips in the same tick and latches."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import pytest
from hypothesis import given
from hypothesis import strategies as st
from pydantic import ValidationError

from gateway.control.safety import (
    CLEAR_FAULT_COMMAND,
    Estimates,
    FaultCode,
    SafetyLimits,
    SafetySupervisor,
)
from gateway.rig.base import SAFE_COMMAND, Command, SensorSample, StatusBits

DT = 1e-3
ENGAGED = Command(duty=0.3, bridge_enabled=True, relay_closed=True)
OK_STATUS = StatusBits.RELAY_CLOSED | StatusBits.BRIDGE_ENABLED


def sample(seq: int, current: float = 0.5, status: StatusBits = OK_STATUS) -> SensorSample:
    return SensorSample(
        seq=seq, t_s=seq * DT, counts_1=0, counts_2=0, loop_current_a=current, status=status
    )


def at(theta_deg: float = 20.0, omega_dps: float = 30.0) -> Estimates:
    th, w = math.radians(theta_deg), math.radians(omega_dps)
    return Estimates(th, w, 0.0, th, w, 0.0)


# Each scenario returns (estimates, sample) for tick k; the violation starts at k == 10.
Scenario = Callable[[int, SafetySupervisor], tuple[Estimates, SensorSample]]


def _position(k: int, sup: SafetySupervisor) -> tuple[Estimates, SensorSample]:
    est = at()
    if k >= 10:
        est.theta_2 = math.radians(150.01)  # just past the default max
    return est, sample(k)


def _current(k: int, sup: SafetySupervisor) -> tuple[Estimates, SensorSample]:
    return at(), sample(k, current=-3.01 if k >= 10 else 2.9)


def _acceleration(k: int, sup: SafetySupervisor) -> tuple[Estimates, SensorSample]:
    est = at()
    est.accel_1 = math.radians(501.0 if k >= 10 else 400.0)
    return est, sample(k)


def _gap(k: int, sup: SafetySupervisor) -> tuple[Estimates, SensorSample]:
    est = at()
    est.theta_1 += math.radians(10.01 if k >= 10 else 9.9)
    return est, sample(k)


def _comms(k: int, sup: SafetySupervisor) -> tuple[Estimates, SensorSample]:
    # Frames stop after tick 6; with a 3 ms limit tick 10 is the first stale
    # beyond the limit (now − last fresh = 4 ms > 3 ms).
    return at(), sample(min(k, 6))


def _estop_ui(k: int, sup: SafetySupervisor) -> tuple[Estimates, SensorSample]:
    if k == 10:
        sup.estop("ui")
    return at(), sample(k)


def _estop_keyboard(k: int, sup: SafetySupervisor) -> tuple[Estimates, SensorSample]:
    if k == 10:
        sup.estop("keyboard")
    return at(), sample(k)


def _estop_button(k: int, sup: SafetySupervisor) -> tuple[Estimates, SensorSample]:
    status = OK_STATUS | StatusBits.ESTOP_BUTTON if k >= 10 else OK_STATUS
    return at(), sample(k, status=status)


def _firmware(k: int, sup: SafetySupervisor) -> tuple[Estimates, SensorSample]:
    status = StatusBits.FIRMWARE_FAULT if k >= 10 else OK_STATUS
    return at(), sample(k, status=status)


def _watchdog(k: int, sup: SafetySupervisor) -> tuple[Estimates, SensorSample]:
    status = StatusBits.WATCHDOG_EXPIRED if k >= 10 else OK_STATUS
    return at(), sample(k, status=status)


SCENARIOS = [
    pytest.param(_position, FaultCode.POSITION, "position", id="position"),
    pytest.param(_current, FaultCode.CURRENT, "current", id="current"),
    pytest.param(_acceleration, FaultCode.ACCELERATION, "acceleration", id="acceleration"),
    pytest.param(_gap, FaultCode.GAP, "gap", id="gap"),
    pytest.param(_comms, FaultCode.COMMS, "comms", id="comms"),
    pytest.param(_estop_ui, FaultCode.ESTOP, "ui", id="estop-ui"),
    pytest.param(_estop_keyboard, FaultCode.ESTOP, "keyboard", id="estop-keyboard"),
    pytest.param(_estop_button, FaultCode.ESTOP, "hardware", id="estop-button"),
    pytest.param(_firmware, FaultCode.FIRMWARE, "firmware", id="firmware-fault"),
    pytest.param(_watchdog, FaultCode.FIRMWARE, "watchdog", id="firmware-watchdog"),
]


@pytest.mark.parametrize(("scenario", "code", "word"), SCENARIOS)
def test_each_limit_trips_in_the_same_tick_and_latches(
    scenario: Scenario, code: FaultCode, word: str
) -> None:
    sup = SafetySupervisor(check_comms=True)
    for k in range(10):
        est, s = scenario(k, sup)
        assert sup.check(k * DT, est, s, ENGAGED) is ENGAGED, f"tripped early at {k}"
    est, s = scenario(10, sup)
    out = sup.check(10 * DT, est, s, ENGAGED)
    # Same tick: relay open, bridge off, both handles free.
    assert out == SAFE_COMMAND and not out.relay_closed and not out.bridge_enabled
    assert sup.fault is not None and sup.fault.code is code
    assert word in (sup.fault.reason + sup.fault.detail).lower()
    assert sup.fault.t_s == pytest.approx(10 * DT)
    # Latched: healthy inputs later do not release it.
    assert sup.check(11 * DT, at(20.0, 0.0), sample(11), ENGAGED) == SAFE_COMMAND
    assert sup.fault.code is code


def _tripped() -> SafetySupervisor:
    sup = SafetySupervisor()
    sup.check(0.0, at(), sample(0), ENGAGED)
    sup.estop("test")
    assert sup.check(DT, at(), sample(1), ENGAGED) == SAFE_COMMAND
    return sup


def test_reset_refused_while_moving() -> None:
    sup = _tripped()
    assert not sup.request_reset(2 * DT, at(20.0, 5.0), sample(2))
    assert "moving" in sup.last_refusal
    assert sup.tripped


@pytest.mark.parametrize(
    "est",
    [
        pytest.param(Estimates(math.radians(151), 0, 0, math.radians(20), 0, 0), id="t1-high"),
        pytest.param(Estimates(math.radians(20), 0, 0, math.radians(-31), 0, 0), id="t2-low"),
        pytest.param(Estimates(math.radians(40), 0, 0, math.radians(20), 0, 0), id="gap"),
    ],
)
def test_reset_refused_outside_limits(est: Estimates) -> None:
    sup = _tripped()
    assert not sup.request_reset(2 * DT, est, sample(2))
    assert sup.tripped and sup.last_refusal


def test_reset_refused_while_button_held() -> None:
    sup = _tripped()
    assert not sup.request_reset(2 * DT, at(20, 0), sample(2, status=StatusBits.ESTOP_BUTTON))
    assert "button" in sup.last_refusal


def test_reset_accepted_at_rest_inside_limits() -> None:
    sup = _tripped()
    assert sup.request_reset(2 * DT, at(20.0, 1.0), sample(2))
    assert sup.fault is None
    assert sup.check(3 * DT, at(), sample(3), ENGAGED) is ENGAGED


def test_firmware_latch_cleared_through_clear_fault() -> None:
    sup = SafetySupervisor()
    fw = StatusBits.FIRMWARE_FAULT
    assert sup.check(0.0, at(), sample(0, status=fw), ENGAGED) == SAFE_COMMAND
    assert sup.request_reset(DT, at(20, 0), sample(1, status=fw))
    # Safe state with clear_fault until the firmware reports clear.
    assert sup.check(2 * DT, at(), sample(2, status=fw), ENGAGED) == CLEAR_FAULT_COMMAND
    assert sup.check(3 * DT, at(), sample(3), ENGAGED) is ENGAGED
    # A latch that never clears trips again after the timeout.
    sup2 = SafetySupervisor()
    sup2.check(0.0, at(), sample(0, status=fw), ENGAGED)
    sup2.request_reset(DT, at(20, 0), sample(1, status=fw))
    t = 0.1
    assert sup2.check(t, at(), sample(100, status=fw), ENGAGED) == SAFE_COMMAND
    assert sup2.tripped


def test_a_rig_that_never_sends_a_fresh_frame_trips_comms_no_grace() -> None:
    """No start-up grace: the comms timeout runs from the first tick, whatever
    the clock reads then, and the same (never refreshed) sample trips it."""
    sup = SafetySupervisor(check_comms=True)
    t0 = 10.0  # engine time is not zero at start-up: measured from tick 1, not t = 0
    never = sample(0)  # the driver's placeholder: no SENSOR frame has arrived
    assert sup.check(t0, at(), never, ENGAGED) is ENGAGED
    assert sup.check(t0 + 3e-3, at(), never, ENGAGED) is ENGAGED  # exactly 3 ms: allowed
    assert sup.check(t0 + 3.001e-3, at(), never, ENGAGED) == SAFE_COMMAND
    assert sup.fault is not None and sup.fault.code is FaultCode.COMMS


def test_self_clocked_stall_is_not_a_comms_fault() -> None:
    sup = SafetySupervisor(check_comms=False)
    sup.check(0.0, at(), sample(0), ENGAGED)
    assert sup.check(0.5, at(), sample(0), ENGAGED) is ENGAGED  # same seq, 500 ms later
    assert not sup.tripped


def test_gap_and_acceleration_ignored_while_handles_free() -> None:
    sup = SafetySupervisor()
    free = Command()
    est = Estimates(math.radians(60), 0, 20.0, math.radians(0), 0, -20.0)  # 1146 °/s²
    assert sup.check(0.0, est, sample(0), free) is free
    assert not sup.tripped
    # Engaging in that state trips at once.
    assert sup.check(DT, est, sample(1), ENGAGED) == SAFE_COMMAND and sup.tripped


def test_duty_clamped_and_nan_trips() -> None:
    sup = SafetySupervisor()
    out = sup.check(0.0, at(), sample(0), replace(ENGAGED, duty=3.0))
    assert out.duty == 1.0 and out.relay_closed
    out = sup.check(DT, at(), sample(1), replace(ENGAGED, duty=math.nan))
    assert out == SAFE_COMMAND and sup.fault is not None
    assert sup.fault.code is FaultCode.INVALID_COMMAND


def test_first_fault_wins() -> None:
    sup = _tripped()
    sup.check(2 * DT, at(200.0), sample(2, current=9.0), ENGAGED)
    assert sup.fault is not None and sup.fault.code is FaultCode.ESTOP


@pytest.mark.parametrize(
    ("field", "kwargs"),
    [
        ("theta_1_min_rad", {"theta_1_min_rad": 1.0, "theta_1_max_rad": 1.0}),
        ("theta_2_min_rad", {"theta_2_min_rad": 2.0, "theta_2_max_rad": 1.0}),
        ("current_max_a", {"current_max_a": -1.0}),
        ("accel_max_rad_s2", {"accel_max_rad_s2": 0.0}),
        ("gap_max_rad", {"gap_max_rad": -0.1}),
        ("comms_timeout_s", {"comms_timeout_s": -3e-3}),
        ("rest_speed_rad_s", {"rest_speed_rad_s": 0.0}),
        ("bogus", {"bogus": 1.0}),
    ],
)
def test_bad_limits_rejected_naming_the_field(field: str, kwargs: dict[str, float]) -> None:
    with pytest.raises(ValidationError, match=field):
        SafetyLimits(**kwargs)  # type: ignore[arg-type]


def test_from_rom_deg() -> None:
    lim = SafetyLimits.from_rom_deg(0.0, 120.0, gap_max_rad=0.1)
    assert lim.theta_2_max_rad == pytest.approx(math.radians(120))
    assert lim.gap_max_rad == 0.1


@given(
    theta_1=st.floats(-1.0, 3.0),
    theta_2=st.floats(-1.0, 3.0),
    current=st.floats(-5.0, 5.0),
    accel=st.floats(-20.0, 20.0),
)
def test_property_command_passes_iff_inside_every_limit(
    theta_1: float, theta_2: float, current: float, accel: float
) -> None:
    lim = SafetyLimits()
    sup = SafetySupervisor(lim)
    est = Estimates(theta_1, 0.0, accel, theta_2, 0.0, -accel)
    out = sup.check(0.0, est, sample(0, current=current), ENGAGED)
    inside = (
        lim.theta_1_min_rad <= theta_1 <= lim.theta_1_max_rad
        and lim.theta_2_min_rad <= theta_2 <= lim.theta_2_max_rad
        and abs(current) <= lim.current_max_a
        and abs(accel) <= lim.accel_max_rad_s2
        and abs(theta_1 - theta_2) <= lim.gap_max_rad
    )
    assert (out is ENGAGED) == inside
    assert (out == SAFE_COMMAND) == (not inside)


def test_position_limit_anticipates_the_coasting_stop() -> None:
    lim = SafetyLimits.from_rom_deg(0.0, 60.0)  # stop_decel 3.5 rad/s², margin 1°
    sup = SafetySupervisor(lim)
    # 55° moving at 60°/s towards the limit: coasts ≈ 8.4° → stop ≈ 63.4° > 61°.
    est = Estimates(math.radians(55), math.radians(60), 0, math.radians(55), math.radians(60), 0)
    assert sup.check(0.0, est, sample(0), ENGAGED) == SAFE_COMMAND
    assert sup.fault is not None and sup.fault.code is FaultCode.POSITION
    assert "coast" in sup.fault.reason
    # Moving away from the limit at the same speed is fine, and so is slow motion.
    for w in (-60.0, 8.0):
        ok = SafetySupervisor(lim)
        e = Estimates(math.radians(55), math.radians(w), 0, math.radians(55), math.radians(w), 0)
        assert ok.check(0.0, e, sample(0), ENGAGED) is ENGAGED
    # Disabled: only the measured angle counts.
    plain = SafetySupervisor(SafetyLimits.from_rom_deg(0.0, 60.0, stop_decel_rad_s2=0.0))
    assert plain.check(0.0, est, sample(0), ENGAGED) is ENGAGED
