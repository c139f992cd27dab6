"""The range-of-motion check's state machine (gateway/control/rom_check.py), on arrays."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gateway.control.rom_check import RomCheck, RomCheckError, RomState, terminal_of
from gateway.control.safety import FaultCode

LO, HI = math.radians(-30.0), math.radians(150.0)


def deg(*values: float) -> list[float]:
    return [math.radians(v) for v in values]


def started(side: str = "left", method: str = "passive") -> RomCheck:
    check = RomCheck()
    check.start(side, method, LO, HI)
    return check


def test_extremes_are_tracked_across_stretches_and_captured() -> None:
    check = started("right", "active")
    assert check.terminal == 2 and check.min_rad is None
    assert check.feed(deg(10, 12, 8), [0, 0, 0])
    assert check.feed(np.radians([20.0, 95.5, 40.0]).tolist(), [0, 0, 0])
    assert not check.feed(deg(40), [0])  # nothing new
    assert check.feed(deg(-4.0, 3.0))  # no fault column: none
    result = check.capture()
    assert check.state is RomState.CAPTURED
    assert math.degrees(result.min_rad) == pytest.approx(-4.0)
    assert math.degrees(result.max_rad) == pytest.approx(95.5)
    assert math.degrees(result.span_rad) == pytest.approx(99.5)
    assert (result.side, result.method) == ("right", "active")
    assert math.degrees(check.angle_rad or 0.0) == pytest.approx(3.0)
    # Ended: more samples change nothing.
    assert not check.feed(deg(120.0))
    assert math.degrees(check.max_rad or 0.0) == pytest.approx(95.5)


def test_non_finite_samples_are_skipped() -> None:
    check = started()
    check.feed([math.nan, math.radians(5.0), math.inf, math.radians(30.0)])
    assert math.degrees(check.min_rad or 0) == pytest.approx(5.0)
    assert math.degrees(check.max_rad or 0) == pytest.approx(30.0)


def test_less_than_five_degrees_is_refused_naming_the_range_and_the_check_goes_on() -> None:
    check = started()
    check.feed(deg(10.0, 14.9))
    with pytest.raises(RomCheckError) as err:
        check.capture()
    assert err.value.field == "range_deg" and "4.9°" in err.value.message
    assert check.running and check.result is None
    check.feed(deg(15.1))  # moved further: now 5.1°
    assert math.degrees(check.capture().span_rad) == pytest.approx(5.1)


def test_extremes_outside_the_rig_limits_are_refused_naming_the_end() -> None:
    check = RomCheck()
    check.start("left", "passive", math.radians(0.0), math.radians(90.0))
    check.feed(deg(-1.0, 50.0))
    with pytest.raises(RomCheckError) as err:
        check.capture()
    assert err.value.field == "min_deg" and "below the rig's limit 0.0°" in err.value.message
    check.cancel()
    check.start("left", "passive", math.radians(0.0), math.radians(90.0))
    check.feed(deg(10.0, 91.0))
    with pytest.raises(RomCheckError) as err:
        check.capture()
    assert err.value.field == "max_deg"


def test_a_fault_ends_the_check_and_the_samples_after_it_do_not_count() -> None:
    check = started()
    assert check.feed(deg(10.0, 60.0, 149.0, 151.0, 170.0), [0, 0, 0, 1, 1])
    assert check.state is RomState.FAULTED and check.fault is FaultCode.POSITION
    assert math.degrees(check.max_rad or 0) == pytest.approx(149.0)  # not 151 or 170
    with pytest.raises(RomCheckError):
        check.capture()
    # A new check can start after a fault (the app refuses while it is latched).
    check.start("left", "active", LO, HI)
    assert check.running and check.fault is None and check.min_rad is None


def test_bad_side_method_and_double_start_name_the_field() -> None:
    check = RomCheck()
    with pytest.raises(RomCheckError) as err:
        check.start("middle", "passive", LO, HI)
    assert err.value.field == "side"
    with pytest.raises(RomCheckError) as err:
        check.start("left", "goniometer", LO, HI)
    assert err.value.field == "method"
    assert check.state is RomState.IDLE
    check.start("left", "passive", LO, HI)
    with pytest.raises(RomCheckError) as err:
        check.start("right", "passive", LO, HI)
    assert err.value.field is None and "already running" in err.value.message
    assert check.side == "left"


def test_capture_or_cancel_without_a_check_is_refused() -> None:
    check = RomCheck()
    with pytest.raises(RomCheckError):
        check.capture()
    with pytest.raises(RomCheckError):
        check.cancel()
    check.start("left", "passive", LO, HI)
    with pytest.raises(RomCheckError, match="no sample"):
        check.capture()
    check.cancel()
    assert check.state is RomState.CANCELLED and not check.running


def test_terminal_of_sides() -> None:
    assert terminal_of("left") == 1 and terminal_of("right") == 2
    with pytest.raises(RomCheckError):
        terminal_of("up")
