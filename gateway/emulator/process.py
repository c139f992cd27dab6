"""Drive ``python -m gateway.emulator`` as a subprocess (tests, benchmarks, tools).

:class:`EmulatorProcess` starts the emulator with the stdin control channel,
reads the port path from its first stdout line, collects the JSON events it
prints, and sends control commands (``garbage 64``, ``unplug``, ...). Closing
stdin ends the emulator, so a crashed test never leaves one behind.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import IO, Any

__all__ = ["EmulatorProcess"]

Event = dict[str, Any]


class EmulatorProcess:
    """One emulator subprocess; use as a context manager."""

    def __init__(
        self,
        args: Sequence[str] = (),
        *,
        link: str | None = None,
        realtime: bool = True,
        start_timeout_s: float = 20.0,
    ) -> None:
        cmd = [sys.executable, "-m", "gateway.emulator", "--pty", "--control", "stdin"]
        if link:
            cmd += ["--link", link]
        # The emulator is real-time by default; ask explicitly either way.
        cmd.append("--realtime" if realtime else "--no-realtime")
        cmd += list(args)
        self.cmd = cmd
        self.events: list[Event] = []
        self._cond = threading.Condition()
        self.proc = subprocess.Popen(
            cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, bufsize=1
        )
        assert self.proc.stdout is not None
        self._path: str | None = None
        self._eof = False
        self._reader = threading.Thread(
            target=self._read, args=(self.proc.stdout,), name="emulator-events", daemon=True
        )
        self._reader.start()
        with self._cond:
            if not self._cond.wait_for(
                lambda: self._path is not None or self._eof, start_timeout_s
            ):
                self.close()
                raise TimeoutError("emulator did not print its port path")
        if self._path is None:
            raise RuntimeError(f"emulator exited with {self.proc.returncode}")

    @property
    def path(self) -> str:
        assert self._path is not None
        return self._path

    def _read(self, stream: IO[str]) -> None:
        first = True
        for line in stream:
            with self._cond:
                if first:
                    self._path = line.strip()
                    first = False
                else:
                    try:
                        self.events.append(json.loads(line))
                    except json.JSONDecodeError:
                        self.events.append({"event": "unparsed", "line": line})
                self._cond.notify_all()
        with self._cond:
            self._eof = True
            self._cond.notify_all()

    # ------------------------------------------------------------ control
    def send(self, command: str) -> None:
        stdin = self.proc.stdin
        assert stdin is not None
        stdin.write(command.rstrip("\n") + "\n")
        stdin.flush()

    def wait_event(
        self,
        match: str | Callable[[Event], bool],
        timeout_s: float = 5.0,
        *,
        since: int = 0,
    ) -> Event:
        """The first event at index ≥ ``since`` matching ``match`` (an event
        kind or a predicate); TimeoutError if none within ``timeout_s``."""
        pred = (lambda e: e.get("event") == match) if isinstance(match, str) else match
        deadline = time.monotonic() + timeout_s
        with self._cond:
            i = since
            while True:
                while i < len(self.events):
                    ev = self.events[i]
                    i += 1
                    if pred(ev):
                        return ev
                remaining = deadline - time.monotonic()
                if remaining <= 0 or (self._eof and i >= len(self.events)):
                    raise TimeoutError(f"no emulator event matching {match!r} in {timeout_s} s")
                self._cond.wait(remaining)

    def mark(self) -> int:
        """Index of the next event (pass as ``since``)."""
        with self._cond:
            return len(self.events)

    def status(self, timeout_s: float = 5.0) -> Event:
        """Ask for and return a fresh ``status`` event."""
        since = self.mark()
        self.send("status")
        return self.wait_event("status", timeout_s, since=since)

    def command(self, command: str, timeout_s: float = 5.0) -> Event:
        """Send a control command and wait for its ``ack``."""
        since = self.mark()
        self.send(command)
        return self.wait_event("ack", timeout_s, since=since)

    def of_kind(self, kind: str) -> list[Event]:
        with self._cond:
            return [e for e in self.events if e.get("event") == kind]

    # ------------------------------------------------------------ lifetime
    def close(self, timeout_s: float = 5.0) -> int | None:
        if self.proc.poll() is None:
            try:
                assert self.proc.stdin is not None
                self.proc.stdin.close()  # EOF → the emulator quits
            except (BrokenPipeError, OSError):
                pass
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout_s)
        self._reader.join(timeout_s)
        return self.proc.returncode

    def __enter__(self) -> EmulatorProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
