"""gateway/backoff.py: the one retry schedule (supervisor, uploader, serial reconnect)."""

from __future__ import annotations

import pytest

from gateway.backoff import Backoff
from gateway.rig.serial.driver import SerialRigConfig


def test_doubles_from_the_first_delay_up_to_the_cap() -> None:
    b = Backoff(0.05, 2.0, 2.0)
    assert [b.delay_s(n) for n in range(1, 9)] == [0.05, 0.1, 0.2, 0.4, 0.8, 1.6, 2.0, 2.0]
    assert b.delay_s(10**6) == 2.0  # no overflow however long the outage


@pytest.mark.parametrize("args", [(0.0, 2.0, 1.0), (1.0, 0.5, 2.0), (2.0, 2.0, 1.0)])
def test_inconsistent_schedules_are_refused(args: tuple[float, float, float]) -> None:
    with pytest.raises(ValueError):
        Backoff(*args)
    with pytest.raises(ValueError):
        Backoff(1.0).delay_s(0)


def test_the_serial_config_refuses_a_cap_below_the_first_delay() -> None:
    # Refused when configured, not later in the reconnect thread.
    with pytest.raises(ValueError, match="backoff_max_s"):
        SerialRigConfig(backoff_initial_s=1.0, backoff_max_s=0.5)
