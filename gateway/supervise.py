"""``python -m gateway supervise -- ARGS``: keep one gateway running, restarting it with backoff.

``make run`` (scripts/run.sh) starts the gateway through this so that a
gateway crash (or ``kill``) costs the rig a few seconds offline instead of
taking the backend down with it. The supervisor is deliberately small:

* it runs ``python -m gateway ARGS`` as a child and waits for it;
* whenever the child exits without having been asked to, it starts it again
  after a delay from :class:`BackoffPolicy`: exponential, capped, and back
  to the first step once a run has lasted ``healthy_s`` (a gateway that ran
  for an hour and then crashed is not "crash-looping");
* SIGINT/SIGTERM stop it: the child gets SIGTERM (its own clean shutdown:
  handles free, journal flushed), SIGKILL after ``grace_s``, and the
  supervisor exits 0. A stop during the backoff sleep ends it at once.

Every exit is restarted, whatever its status: 0 is what a gateway returns to
a plain ``kill``, and 2 ("bad configuration") also covers "the port is still
held by the dead gateway's websocket process", which clears by itself. The
cap keeps a truly broken configuration to one line of log every ``max_s``.

The loop (:class:`Supervisor`) takes its clock, sleep and child factory as
arguments, so its timing is unit-tested without real time or processes.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import logging
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from types import FrameType
from typing import Protocol

from gateway.backoff import Backoff

__all__ = ["BackoffPolicy", "Child", "Supervisor", "main"]

log = logging.getLogger("gateway.supervise")


@dataclass(frozen=True)
class BackoffPolicy(Backoff):
    """Restart delays (:class:`gateway.backoff.Backoff`) after the n-th quick failure."""

    #: A run at least this long counts as healthy: the next delay starts over.
    healthy_s: float = 60.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.healthy_s > 0:
            raise ValueError(f"inconsistent backoff policy: {self}")

    def failures_after(self, failures: int, ran_s: float) -> int:
        """Consecutive quick failures once a run of ``ran_s`` seconds has ended."""
        return 1 if ran_s >= self.healthy_s else failures + 1


class Child(Protocol):
    """The part of :class:`subprocess.Popen` the supervisor uses."""

    @property
    def pid(self) -> int: ...

    def wait(self, timeout: float | None = None) -> int: ...

    def terminate(self) -> None: ...

    def kill(self) -> None: ...


@dataclass(frozen=True)
class Exit:
    """One ended run of the child (for logs and tests)."""

    code: int
    ran_s: float
    #: Delay before the next start (None: the supervisor was stopping).
    restart_in_s: float | None


class Supervisor:
    """Runs ``spawn()`` again each time its child ends, until :meth:`stop`.

    ``clock`` is monotonic seconds; ``sleep(s)`` returns True when the wait
    was cut short by :meth:`stop` (the default sleeps in ``poll_s`` steps,
    checking a flag: :meth:`stop` runs in a signal handler, where taking a
    lock the interrupted code may hold, as ``threading.Event`` does, could
    deadlock). ``poll_s`` is also how often a stopping supervisor checks
    whether the child has outlived ``grace_s``.
    """

    def __init__(
        self,
        spawn: Callable[[], Child],
        policy: BackoffPolicy | None = None,
        *,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], bool] | None = None,
        grace_s: float = 15.0,
        poll_s: float = 0.2,
    ) -> None:
        self.policy = policy or BackoffPolicy()
        self._spawn = spawn
        self._clock = clock
        self._stopping = False
        self._sleep = sleep or self._sleep_unless_stopped
        self.grace_s = grace_s
        self.poll_s = poll_s
        self._child: Child | None = None
        self._stop_at: float | None = None
        self.exits: list[Exit] = []

    @property
    def stopping(self) -> bool:
        return self._stopping

    def _sleep_unless_stopped(self, seconds: float) -> bool:
        end = self._clock() + seconds
        while not self._stopping:
            left = end - self._clock()
            if left <= 0:
                return False
            time.sleep(min(left, self.poll_s))
        return True

    def stop(self) -> None:
        """Ask the child to stop (SIGTERM) and the loop to end; safe in a signal handler."""
        if self._stop_at is None:
            self._stop_at = self._clock()
        self._stopping = True
        child = self._child
        if child is not None:
            with contextlib.suppress(ProcessLookupError, OSError):
                child.terminate()

    def run(self) -> int:
        """Supervise until stopped; returns 0 (the exit status for ``python -m``)."""
        failures = 0
        while not self.stopping:
            started = self._clock()
            child = self._spawn()
            self._child = child
            if self.stopping:  # stop() ran between the check and the spawn
                with contextlib.suppress(ProcessLookupError, OSError):
                    child.terminate()
            code = self._wait(child)
            self._child = None
            ran_s = self._clock() - started
            if self.stopping:
                self.exits.append(Exit(code, ran_s, None))
                log.info("gateway (pid %d) stopped with status %d", child.pid, code)
                break
            failures = self.policy.failures_after(failures, ran_s)
            delay = self.policy.delay_s(failures)
            self.exits.append(Exit(code, ran_s, delay))
            streak = (
                "after a healthy run"
                if failures == 1 and ran_s >= self.policy.healthy_s
                else f"quick failure {failures} in a row"
            )
            log.warning(
                "gateway (pid %d) exited with status %d after %.1f s; restarting in %.1f s (%s)",
                child.pid,
                code,
                ran_s,
                delay,
                streak,
            )
            if self._sleep(delay):
                break
        return 0

    def _wait(self, child: Child) -> int:
        while True:
            try:
                return child.wait(timeout=self.poll_s)
            except subprocess.TimeoutExpired:
                stop_at = self._stop_at
                if stop_at is not None and self._clock() - stop_at > self.grace_s:
                    log.warning(
                        "gateway (pid %d) ignored SIGTERM for %.0f s: killing it",
                        child.pid,
                        self.grace_s,
                    )
                    with contextlib.suppress(ProcessLookupError, OSError):
                        child.kill()


# ---------------------------------------------------------------------- CLI
def _die_with_parent() -> None:  # pragma: no cover - runs in the forked child
    # Linux: the gateway gets SIGTERM if the supervisor itself is killed
    # (kill -9), so no orphan keeps the rig and the port.
    with contextlib.suppress(Exception):
        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m gateway supervise",
        description="Run 'python -m gateway GATEWAY_ARGS', restarting it with backoff when it "
        "exits; SIGINT/SIGTERM stop both.",
    )
    p.add_argument(
        "--initial-backoff",
        type=float,
        default=BackoffPolicy.initial_s,
        metavar="S",
        help="first restart delay (default %(default)s s)",
    )
    p.add_argument(
        "--max-backoff",
        type=float,
        default=BackoffPolicy.max_s,
        metavar="S",
        help="longest restart delay (default %(default)s s)",
    )
    p.add_argument(
        "--healthy",
        type=float,
        default=BackoffPolicy.healthy_s,
        metavar="S",
        help="a run this long resets the delay (default %(default)s s)",
    )
    p.add_argument(
        "gateway_args",
        nargs=argparse.REMAINDER,
        help="after '--': the gateway's own arguments, e.g. --rig sim --ws-port 8765",
    )
    return p


def main(argv: Sequence[str] | None = None) -> int:
    p = build_parser()
    args = p.parse_args(argv)
    rest = list(args.gateway_args)
    if rest[:1] == ["--"]:
        rest = rest[1:]
    if not rest:
        p.error("give the gateway's arguments after '--', e.g. -- --rig sim --ws-port 8765")
    try:
        policy = BackoffPolicy(args.initial_backoff, 2.0, args.max_backoff, args.healthy)
    except ValueError as exc:
        p.error(str(exc))
    logging.basicConfig(
        level=logging.INFO,
        stream=sys.stderr,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    command = [sys.executable, "-m", "gateway", *rest]

    def spawn() -> Child:
        return subprocess.Popen(command, preexec_fn=_die_with_parent)

    supervisor = Supervisor(spawn, policy)

    def on_signal(_sig: int, _frame: FrameType | None) -> None:
        supervisor.stop()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    log.info("supervising: %s", " ".join(command))
    return supervisor.run()
