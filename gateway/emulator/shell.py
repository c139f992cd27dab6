"""The emulator's I/O shell: a pseudo-terminal, a 1 kHz clock, a control channel.

:class:`PtyPort` is one ``os.openpty()`` pair in raw mode; the gateway opens
the *slave* path like any serial port. :class:`Emulator` paces
:meth:`Firmware.step <gateway.emulator.firmware.Firmware.step>` at 1 kHz on its
own monotonic clock, moves bytes between the pty and the firmware through the
:class:`~gateway.emulator.faults.FaultInjector`, and prints events as JSON
lines on stdout (the first stdout line is the port path, plain text).

Control channel (``--control stdin``): one command per line —
``garbage N``, ``flip N``, ``drop N``, ``rxflip N``, ``clear`` (cancel pending
faults), ``unplug``, ``replug``,
``estop on|off``, ``push SIDE NM`` (a steady torque on handle SIDE, 1 or 2, in
N·m at the handle; ``push SIDE 0`` lets go), ``hand SIDE DEG`` (a hand moves
handle SIDE to DEG at a steady 10 °/s and holds it there, as a therapist moving
a limb; ``hand SIDE off`` lets go), ``status``, ``quit``. Each is acknowledged
with an ``{"event": "ack", ...}`` line (``status`` with a
``{"event": "status", ...}`` line instead). Stdin EOF ends the emulator, so it
never outlives its test.

Pacing: a period that starts late is run once, not replayed — the emulator's
firmware clock (period count) pauses when the process is descheduled, like a
stalled MCU's would; ``overruns``/``skipped`` in ``status`` count it.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import math
import os
import queue
import sys
import termios
import threading
import time
import tty
from collections.abc import Callable
from typing import Any, TextIO

from gateway.emulator.faults import FaultInjector
from gateway.emulator.firmware import Firmware

__all__ = ["Emulator", "PeriodicFault", "PtyPort"]

#: Unsent bytes beyond this are dropped whole-frame-wise (a full UART FIFO).
_TX_BACKLOG_MAX = 16384


class PtyPort:
    """A raw pseudo-terminal pair; ``path`` is the slave side for the gateway.

    ``link``: optional symlink kept pointing at the current slave, so a
    gateway can reopen the same path after ``close()`` + ``open()`` (an
    unplug/replug gives a new /dev/pts/N, as a real USB re-enumeration can).
    """

    def __init__(self, link: str | None = None) -> None:
        self.link = link
        self.master = -1
        self.slave = -1
        self.slave_path = ""
        self._backlog = bytearray()
        self.tx_dropped = 0

    @property
    def is_open(self) -> bool:
        return self.master >= 0

    @property
    def path(self) -> str:
        return self.link or self.slave_path

    def open(self) -> str:
        master, slave = os.openpty()
        # Raw mode on the slave (the tty's line discipline lives there): no
        # echo, no CR/LF mangling, no ^C/^S interpretation of binary frames.
        tty.setraw(slave, termios.TCSANOW)
        fl = fcntl.fcntl(master, fcntl.F_GETFL)
        fcntl.fcntl(master, fcntl.F_SETFL, fl | os.O_NONBLOCK)
        # We keep our slave fd open: without it, master writes before the
        # gateway opens the port would fail with EIO.
        self.master, self.slave = master, slave
        self.slave_path = os.ttyname(slave)
        self._backlog.clear()
        if self.link:
            tmp = f"{self.link}.tmp{os.getpid()}"
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            os.symlink(self.slave_path, tmp)
            os.replace(tmp, self.link)  # atomic: the path is never missing mid-swap
        return self.path

    def close(self) -> None:
        """Unplug: the gateway's next read sees EOF/EIO and the path vanishes."""
        if self.link:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.link)
        for fd in (self.master, self.slave):
            if fd >= 0:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self.master = self.slave = -1
        self._backlog.clear()

    def read(self) -> bytes:
        if self.master < 0:
            return b""
        chunks = []
        while True:
            try:
                data = os.read(self.master, 4096)
            except (BlockingIOError, OSError):
                break
            if not data:
                break
            chunks.append(data)
            if len(data) < 4096:
                break
        return b"".join(chunks)

    def write(self, data: bytes) -> None:
        if self.master < 0:
            return
        buf = self._backlog
        if len(buf) + len(data) > _TX_BACKLOG_MAX:
            self.tx_dropped += 1  # nobody is reading: drop the new frames whole
        else:
            buf += data
        if not buf:
            return
        try:
            n = os.write(self.master, buf)
        except (BlockingIOError, OSError):
            return
        del buf[:n]


class PeriodicFault:
    """A fault repeated every ``every_ms`` firmware periods (CLI flags)."""

    __slots__ = ("action", "every_ms", "next_tick")

    def __init__(self, every_ms: int, action: Callable[[], None]) -> None:
        self.every_ms = max(1, every_ms)
        self.next_tick = self.every_ms
        self.action = action


class Emulator:
    """Runs a :class:`Firmware` behind a :class:`PtyPort` at 1 kHz."""

    def __init__(
        self,
        firmware: Firmware,
        port: PtyPort,
        injector: FaultInjector | None = None,
        *,
        out: TextIO | None = None,
        period_s: float = 1e-3,
    ) -> None:
        self.firmware = firmware
        self.port = port
        self.injector = injector if injector is not None else FaultInjector()
        self.out = out if out is not None else sys.stdout
        self.period_s = period_s
        self.controls: queue.SimpleQueue[str] = queue.SimpleQueue()
        self.periodic: list[PeriodicFault] = []
        #: Hands on handles (``hand`` command): side → [target rad, goal rad, target rad/s].
        self._hands: dict[int, list[float]] = {}
        self.unplug_at: int | None = None
        self.replug_after: int | None = None
        self._replug_at: int | None = None
        self.stop = threading.Event()
        self.overruns = 0
        self.skipped = 0

    # ------------------------------------------------------------ events
    def emit(self, event: dict[str, Any]) -> None:
        event.setdefault("tick", self.firmware.ticks)
        event["wall_s"] = round(time.monotonic(), 6)
        try:
            self.out.write(json.dumps(event) + "\n")
            self.out.flush()
        except (BrokenPipeError, ValueError):
            self.stop.set()  # whoever was listening is gone

    def status(self) -> dict[str, Any]:
        return {
            "event": "status",
            **self.firmware.snapshot(),
            **self.injector.stats(),
            "plugged": self.port.is_open,
            "path": self.port.path,
            "overruns": self.overruns,
            "skipped": self.skipped,
            "tx_dropped": self.port.tx_dropped,
        }

    # ------------------------------------------------------------ control
    def control(self, line: str) -> None:
        """Execute one control command (loop thread only)."""
        words = line.split()
        if not words:
            return
        cmd, args = words[0].lower(), words[1:]
        n = int(args[0]) if args and args[0].lstrip("-").isdigit() else 1
        inj = self.injector
        if cmd == "garbage":
            inj.garbage(n)
        elif cmd == "flip":
            inj.flip(n)
        elif cmd == "drop":
            inj.drop(n)
        elif cmd == "rxflip":
            inj.rx_flip(n)
        elif cmd == "clear":
            inj.clear()
        elif cmd == "unplug":
            self.unplug()
        elif cmd == "replug":
            self.replug()
        elif cmd == "estop":
            self.firmware.set_estop(bool(args) and args[0].lower() in ("on", "1", "press"))
        elif cmd == "hand":
            try:
                side = int(args[0])
                goal = None if args[1].lower() == "off" else math.radians(float(args[1]))
            except (IndexError, ValueError):
                side, goal = 0, None
            if side not in (1, 2) or (goal is not None and not math.isfinite(goal)):
                self.emit({"event": "error", "reason": "hand needs SIDE (1 or 2) and DEG or off"})
                return
            if goal is None:
                self._hands.pop(side, None)
                setattr(self.firmware.rig, f"external_torque_{side}_nm", 0.0)
            else:
                physics = self.firmware.rig.physics
                here = physics.theta_1 if side == 1 else physics.theta_2
                start, speed = self._hands[side][0::2] if side in self._hands else (here, 0.0)
                self._hands[side] = [start, goal, speed]
        elif cmd == "push":
            # A hand on a handle (e.g. a range-of-motion check): the physics' bench torque.
            try:
                side, torque = int(args[0]), float(args[1])
            except (IndexError, ValueError):
                side, torque = 0, 0.0
            if side not in (1, 2) or not math.isfinite(torque):
                self.emit({"event": "error", "reason": "push needs SIDE (1 or 2) and N·m"})
                return
            setattr(self.firmware.rig, f"external_torque_{side}_nm", torque)
        elif cmd == "status":
            self.emit(self.status())
            return
        elif cmd in ("quit", "exit"):
            self.stop.set()
        else:
            self.emit({"event": "error", "reason": f"unknown control command {line.strip()!r}"})
            return
        self.emit({"event": "ack", "command": cmd, "n": n})

    def unplug(self) -> None:
        if self.port.is_open:
            self.port.close()
            self.emit({"event": "unplugged"})
            if self.replug_after is not None:
                self._replug_at = self.firmware.ticks + self.replug_after

    def replug(self) -> None:
        if not self.port.is_open:
            path = self.port.open()
            self.emit({"event": "plugged", "path": path, "slave": self.port.slave_path})

    def _read_controls(self, stream: TextIO) -> None:
        for line in stream:
            self.controls.put(line)
        self.controls.put("quit")  # EOF: the controlling process is gone

    def start_control_thread(self, stream: TextIO) -> None:
        threading.Thread(
            target=self._read_controls, args=(stream,), name="emulator-control", daemon=True
        ).start()

    #: A hand on a handle (``hand``): how fast it moves the handle, how quickly it
    #: speeds up and slows down, how firmly it holds it (N·m/rad, N·m·s/rad) and at
    #: most how hard it pushes (N·m). Our choices: stiff enough to beat the handle's
    #: no-load friction, slow enough that the supervisor's coasting-stop check sees a
    #: person, not a flung handle, and never a step in speed (a reversal in one tick
    #: tripped the firmware's acceleration limit on the bare handle).
    HAND_SPEED_RAD_S = math.radians(10.0)
    HAND_ACCEL_RAD_S2 = math.radians(40.0)
    HAND_STIFFNESS = 30.0
    HAND_DAMPING = 4.0
    HAND_MAX_NM = 3.0

    def _hand_torques(self) -> None:
        """One tick of each hand: its target slews towards the goal, the torque follows."""
        rig = self.firmware.rig
        physics = rig.physics
        dt = self.period_s
        accel = self.HAND_ACCEL_RAD_S2
        for side, hand in self._hands.items():
            target, goal, speed = hand
            # Trapezoidal move: the speed that still stops at the goal, reached at `accel`.
            gap = goal - target
            wanted = math.copysign(min(self.HAND_SPEED_RAD_S, math.sqrt(2 * accel * abs(gap))), gap)
            speed += max(-accel * dt, min(accel * dt, wanted - speed))
            target += speed * dt
            if (goal - target) * gap <= 0.0 and abs(speed) <= accel * dt:
                target, speed = goal, 0.0  # arrived: hold there
            hand[0], hand[2] = target, speed
            theta, omega = (
                (physics.theta_1, physics.omega_1)
                if side == 1
                else (physics.theta_2, physics.omega_2)
            )
            tau = self.HAND_STIFFNESS * (target - theta) + self.HAND_DAMPING * (speed - omega)
            tau = max(-self.HAND_MAX_NM, min(self.HAND_MAX_NM, tau))
            setattr(rig, f"external_torque_{side}_nm", tau)

    # ------------------------------------------------------------ the loop
    def run(self, max_ticks: int | None = None) -> None:
        fw, port, inj = self.firmware, self.port, self.injector
        period = self.period_s
        clock = time.perf_counter
        next_t = clock()
        while not self.stop.is_set():
            while True:
                try:
                    line = self.controls.get_nowait()
                except queue.Empty:
                    break
                self.control(line)
            tick = fw.ticks + 1
            for p in self.periodic:
                if tick >= p.next_tick:
                    p.action()
                    p.next_tick += p.every_ms
            if self.unplug_at is not None and tick >= self.unplug_at:
                self.unplug_at = None
                self.unplug()
            if self._replug_at is not None and tick >= self._replug_at:
                self._replug_at = None
                self.replug()
            if self._hands:
                self._hand_torques()
            rx = inj.rx(port.read()) if port.is_open else b""
            frames = fw.step(rx, time.monotonic())
            if port.is_open:
                port.write(inj.tx(frames))
            if fw.events:
                for ev in fw.events:
                    self.emit(ev)
                fw.events.clear()
            if max_ticks is not None and fw.ticks >= max_ticks:
                break
            next_t += period
            now = clock()
            if now > next_t + period:
                # Late by more than a period: run the next one now, never a
                # catch-up burst (the firmware clock pauses with the process).
                missed = int((now - next_t) / period)
                self.overruns += 1
                self.skipped += missed
                next_t = now
            else:
                delay = next_t - now
                if delay > 0.0:
                    time.sleep(delay)
