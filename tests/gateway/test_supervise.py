"""gateway/supervise.py: the restart loop and its backoff, with an injected clock and sleep."""

from __future__ import annotations

import subprocess
from dataclasses import dataclass, field

import pytest
from hypothesis import given
from hypothesis import strategies as st

from gateway.supervise import BackoffPolicy, Supervisor


class FakeClock:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


@dataclass
class FakeChild:
    """Exits with ``code`` after ``runs_s`` of fake time (on its first wait)."""

    clock: FakeClock
    runs_s: float
    code: int = 1
    pid: int = 4242
    ignores_term: bool = False
    terminated: int = 0
    killed: int = 0
    waits: int = 0
    _done: bool = field(default=False)

    def wait(self, timeout: float | None = None) -> int:
        self.waits += 1
        if self._done:
            return self.code
        if (self.terminated and not self.ignores_term) or self.killed:
            self._done = True
            return -15 if not self.killed else -9
        if self.runs_s <= (timeout if timeout is not None else float("inf")):
            self.clock.now += self.runs_s
            self._done = True
            return self.code
        self.clock.now += timeout or 0.0
        self.runs_s -= timeout or 0.0
        raise subprocess.TimeoutExpired("gateway", timeout or 0.0)

    def terminate(self) -> None:
        self.terminated += 1

    def kill(self) -> None:
        self.killed += 1


def test_delays_double_up_to_the_cap() -> None:
    policy = BackoffPolicy(initial_s=0.5, factor=2.0, max_s=10.0, healthy_s=60.0)
    assert [policy.delay_s(n) for n in range(1, 8)] == [0.5, 1.0, 2.0, 4.0, 8.0, 10.0, 10.0]
    assert policy.delay_s(10**6) == 10.0  # no overflow far past the cap


def test_a_healthy_run_resets_the_count_and_a_quick_one_adds_to_it() -> None:
    policy = BackoffPolicy(healthy_s=60.0)
    assert policy.failures_after(5, ran_s=60.0) == 1
    assert policy.failures_after(5, ran_s=59.9) == 6
    assert policy.failures_after(0, ran_s=0.1) == 1


@pytest.mark.parametrize(
    "kw", [{"initial_s": 0.0}, {"factor": 0.5}, {"max_s": 0.1, "initial_s": 1.0}, {"healthy_s": 0}]
)
def test_inconsistent_policies_are_refused(kw: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        BackoffPolicy(**kw)


@given(st.integers(1, 10_000), st.floats(0.01, 5), st.floats(1, 4), st.floats(5, 120))
def test_delay_is_monotonic_and_bounded(n: int, initial: float, factor: float, cap: float) -> None:
    policy = BackoffPolicy(initial_s=initial, factor=factor, max_s=cap)
    assert initial <= policy.delay_s(n) <= cap
    assert policy.delay_s(n) <= policy.delay_s(n + 1)


def run_supervisor(
    runs: list[tuple[float, int]], policy: BackoffPolicy
) -> tuple[Supervisor, list[float]]:
    """Children that run for the given (seconds, status) in turn; stop when they run out."""
    clock = FakeClock()
    slept: list[float] = []
    queue = list(runs)
    sup: Supervisor

    def spawn() -> FakeChild:
        ran_s, code = queue.pop(0)
        if not queue:
            sup.stop()  # the last child is stopped as it starts
        return FakeChild(clock, ran_s, code)

    def sleep(seconds: float) -> bool:
        slept.append(seconds)
        clock.now += seconds
        return False

    sup = Supervisor(spawn, policy, clock=clock, sleep=sleep, poll_s=1.0)
    assert sup.run() == 0
    return sup, slept


def test_quick_crashes_back_off_and_a_long_run_starts_over() -> None:
    policy = BackoffPolicy(initial_s=0.5, factor=2.0, max_s=4.0, healthy_s=30.0)
    # 4 quick crashes, one healthy 45 s run that then crashes, one quick crash, then stopped.
    runs = [(0.2, 1), (0.2, 2), (0.2, 1), (0.2, -9), (45.0, 1), (0.2, 0), (100.0, 0)]
    sup, slept = run_supervisor(runs, policy)
    assert slept == [0.5, 1.0, 2.0, 4.0, 0.5, 1.0]
    assert [e.code for e in sup.exits][:6] == [1, 2, 1, -9, 1, 0]
    assert sup.exits[-1].restart_in_s is None  # the stopped one is not restarted


def test_stop_during_the_backoff_sleep_ends_the_loop_without_a_new_child() -> None:
    clock = FakeClock()
    spawned: list[FakeChild] = []
    sup: Supervisor

    def spawn() -> FakeChild:
        child = FakeChild(clock, 0.1, 1)
        spawned.append(child)
        return child

    def sleep(seconds: float) -> bool:
        sup.stop()  # SIGINT arrives while waiting to restart
        return True

    sup = Supervisor(spawn, BackoffPolicy(), clock=clock, sleep=sleep)
    assert sup.run() == 0
    assert len(spawned) == 1


def test_stop_terminates_the_child_and_kills_it_after_the_grace_period() -> None:
    clock = FakeClock()
    child = FakeChild(clock, runs_s=1e9, ignores_term=True)
    sup: Supervisor

    def spawn() -> FakeChild:
        return child

    sup = Supervisor(
        spawn, BackoffPolicy(), clock=clock, sleep=lambda s: False, grace_s=10.0, poll_s=1.0
    )
    # Stop once the child has been waited on a few times (as a signal would).
    real_wait = child.wait

    def wait(timeout: float | None = None) -> int:
        if child.waits == 3:
            sup.stop()
        return real_wait(timeout)

    child.wait = wait  # type: ignore[method-assign]
    assert sup.run() == 0
    assert child.terminated == 1
    assert child.killed == 1
    # Killed only once the grace period had passed (fake seconds since stop()).
    assert sup.exits[-1].code == -9


def test_a_child_that_honours_sigterm_is_not_killed() -> None:
    clock = FakeClock()
    child = FakeChild(clock, runs_s=1e9)
    sup = Supervisor(lambda: child, BackoffPolicy(), clock=clock, sleep=lambda s: False, poll_s=1.0)
    real_wait = child.wait

    def wait(timeout: float | None = None) -> int:
        if child.waits == 2:
            sup.stop()
        return real_wait(timeout)

    child.wait = wait  # type: ignore[method-assign]
    sup.run()
    assert (child.terminated, child.killed) == (1, 0)


def test_cli_needs_the_gateway_arguments() -> None:
    from gateway.supervise import main

    with pytest.raises(SystemExit) as exc:
        main(["--max-backoff", "5"])
    assert exc.value.code == 2
