"""Serial rig driver: :class:`SerialRig`, a thin pyserial shell around the codec.

Device-clocked (DESIGN.md §1, like libfranka): the rig streams one SENSOR frame
per millisecond and :meth:`SerialRig.read` blocks until the next one arrives;
:meth:`SerialRig.write` answers it with exactly one COMMAND frame. An overrun on
the host is never caught up: ``read`` drains everything the port holds and
returns the *newest* frame (the older ones are counted as ``skipped_frames``,
and the engine sees the jump in ``SensorSample.seq``).

Comms loss is detected by the supervisor, not here (SPEC §3,
``SafetySupervisor.check_tick``): it latches ``comms`` when ``sample.seq`` has
not changed for ``SafetyLimits.comms_timeout_s``. So when no frame arrives,
``read`` gives up after ``frame_timeout_s`` (by default the supervisor's comms
timeout) and returns the *previous* sample unchanged — same ``seq`` — which is
exactly what the supervisor reads as "no fresh frame". Returning no later than
the timeout is what lets the check fire on time even though the loop is paced
by the very frames that stopped.

Lifecycle (ros2_control, DESIGN.md §5):

* ``configure()`` opens the port (:class:`SerialPortError` if it does not exist,
  is busy or is not a serial device) and performs the HELLO / HELLO_ACK version
  handshake (:class:`HandshakeError`); the rig's gear ratios come from the ack.
  Build the :class:`~gateway.engine.TickEngine` *after* ``configure()``: it
  reads ``rig.gear_ratios`` in its constructor.
* ``activate()`` sends the firmware's own LIMITS (a little wider than the host
  supervisor's, so the host trips first and the firmware is the backstop) and
  waits for the acknowledgement (:class:`LimitsRejectedError`).
  :meth:`SerialRig.send_limits` sends new ones at session start.
* ``deactivate()`` re-sends HELLO: the firmware drops its limits and disarms its
  watchdog, so an idle rig does not latch a watchdog fault; frames keep
  streaming (inactive = monitoring).
* ``finalize()`` leaves the outputs off and closes the port.

When the port disappears (USB unplugged, emulator closed) the driver closes it,
keeps returning the stale sample (so the supervisor latches ``comms``; the
driver never clears a fault itself) and reopens it from a background thread
with exponential backoff, redoing the handshake and reloading the limits. The
RT thread never blocks on that work: the new port is handed over only when it
is ready.

Threading: ``read``/``write`` belong to the tick thread. ``send_limits`` and
``counters`` may be called from any thread. Lifecycle calls must not run
concurrently with the tick loop (stop the engine first).
"""

from __future__ import annotations

import contextlib
import fcntl
import logging
import math
import os
import random
import select
import threading
import time
from collections import deque

import serial
from pydantic import BaseModel, ConfigDict, Field, model_validator

from gateway.backoff import Backoff
from gateway.control.safety import SafetyLimits
from gateway.rig.base import (
    COUNTS_PER_MOTOR_REV,
    SAFE_COMMAND,
    Command,
    Rig,
    RigState,
    SensorSample,
    StatusBits,
)
from gateway.rig.serial.codec import (
    DUTY_SCALE,
    PROTOCOL_VERSION,
    SEQ_MODULUS,
    CommandFlags,
    CommandFrame,
    Decoder,
    FirmwareFault,
    Frame,
    LimitsFrame,
    SensorFrame,
    StatusFlags,
    StatusFrame,
    encode,
)
from gateway.rig.serial.hostlink import (
    FirmwareInfo,
    HandshakeError,
    HelloExchange,
    LimitsExchange,
    LimitsRejectedError,
    LinkReceiver,
    SerialPortError,
    SerialRigError,
    check_rig,
    fault_name,
)
from training.envelope import Envelope

__all__ = [
    "FirmwareInfo",
    "HandshakeError",
    "LimitsRejectedError",
    "SerialPortError",
    "SerialRig",
    "SerialRigConfig",
    "SerialRigError",
    "firmware_limits",
]

log = logging.getLogger("gateway.rig.serial")

_SEQ_MASK = SEQ_MODULUS - 1
#: Bytes per os.read; a full read means more may be waiting.
_CHUNK = 4096
_LIMITS_LOADED = int(StatusFlags.LIMITS_LOADED)
_BRIDGE = int(CommandFlags.BRIDGE_ENABLE)
_RELAY = int(CommandFlags.RELAY_CLOSE)
_CLEAR = int(CommandFlags.CLEAR_FAULT)
_TORQUE_BIT = int(StatusBits.TORQUE_CHANNELS)
#: wire status word → StatusBits (constructing an IntFlag costs µs per tick)
_STATUS_CACHE: dict[int, StatusBits] = {}


# ----------------------------------------------------------------- config
class SerialRigConfig(BaseModel):
    """Link timing and firmware-limit margins. Every timing limit is configurable
    (SPEC §3); the defaults are the protocol's (docs/serial-protocol.md)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    baudrate: int = Field(921_600, gt=0, description="UART speed (ignored by CDC-ACM and ptys)")
    frame_timeout_s: float | None = Field(
        None,
        gt=0.0,
        description=(
            "longest read() waits for a sensor frame before returning the stale sample; "
            "None: the supervisor's comms_timeout_s, so its comms check fires on time"
        ),
    )
    handshake_timeout_s: float = Field(2.0, gt=0.0, description="give up HELLO after this")
    hello_retry_s: float = Field(0.1, gt=0.0, description="HELLO is re-sent this often")
    limits_ack_timeout_s: float = Field(0.5, gt=0.0, description="wait for the LIMITS STATUS")
    watchdog_s: float = Field(
        5e-3, ge=1e-3, le=0.1, description="firmware command watchdog sent in LIMITS"
    )
    position_margin_rad: float = Field(
        math.radians(2.0),
        ge=0.0,
        description="firmware position limits are the supervisor's widened by this",
    )
    current_margin_a: float = Field(
        0.3, ge=0.0, description="firmware current limit = supervisor's + this"
    )
    accel_factor: float = Field(
        1.5, ge=1.0, description="firmware acceleration limit = supervisor's × this"
    )
    reconnect: bool = Field(True, description="reopen the port in the background when lost")
    backoff_initial_s: float = Field(0.05, gt=0.0, description="first reconnect delay")
    backoff_max_s: float = Field(2.0, gt=0.0, description="reconnect delay cap (doubling)")
    expect_gear_ratios: tuple[float, float] | None = Field(
        None, description="if set, the rig's HELLO_ACK must report these ratios"
    )

    @model_validator(mode="after")
    def _backoff_is_consistent(self) -> SerialRigConfig:
        # Refused here, at configuration, not in the reconnect thread (gateway.backoff).
        if self.backoff_max_s < self.backoff_initial_s:
            raise ValueError("backoff_max_s must be at least backoff_initial_s")
        return self


def firmware_limits(
    limits: SafetyLimits,
    gear_ratios: tuple[float, float],
    config: SerialRigConfig | None = None,
    seq: int = 0,
    counts_per_rev: int = COUNTS_PER_MOTOR_REV,
    hard_limits: Envelope | None = None,
) -> LimitsFrame:
    """The LIMITS frame for the host ``limits``: wider by the config's margins,
    so the host supervisor trips first and the firmware is the backstop, but
    never beyond ``hard_limits`` (the firmware's own, when it reports them).

    ``limits`` must already be the effective envelope (training.envelope):
    the margin is the only widening, and only of the backstop.
    """
    cfg = config if config is not None else SerialRigConfig()
    env = limits.envelope.widened(cfg.position_margin_rad, cap=hard_limits)
    return LimitsFrame.from_si(
        seq,
        position_limits_rad=(
            (env.theta_1_min_rad, env.theta_1_max_rad),
            (env.theta_2_min_rad, env.theta_2_max_rad),
        ),
        gear_ratios=gear_ratios,
        current_limit_a=limits.current_max_a + cfg.current_margin_a,
        accel_limit_rad_s2=limits.accel_max_rad_s2 * cfg.accel_factor,
        watchdog_s=cfg.watchdog_s,
        counts_per_rev=counts_per_rev,
    )


# ----------------------------------------------------------------- port I/O
_HANGUP = select.POLLHUP | select.POLLERR | select.POLLNVAL


#: Consecutive "readable, 0 bytes" results taken as a hang-up (see read_after_wait).
_MAX_EMPTY_READS = 1000


class _Hangup(OSError):
    """The port went away under us."""


class _Link:
    """One open port: the pyserial object (open, termios, exclusive lock) and
    its raw non-blocking fd, which the hot path uses directly."""

    __slots__ = ("_poll", "empty_reads", "fd", "ser")

    def __init__(self, path: str, baudrate: int) -> None:
        try:
            # exclusive=True takes an flock: a second gateway on the same rig
            # gets "busy" instead of interleaving commands with ours.
            self.ser = serial.Serial(path, baudrate=baudrate, timeout=0, exclusive=True)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise SerialPortError(_port_message(path, exc)) from None
        self.fd = self.ser.fileno()
        self.empty_reads = 0
        self._poll = select.poll()
        self._poll.register(self.fd, select.POLLIN | _HANGUP)
        fl = fcntl.fcntl(self.fd, fcntl.F_GETFL)
        fcntl.fcntl(self.fd, fcntl.F_SETFL, fl | os.O_NONBLOCK)
        with contextlib.suppress(serial.SerialException, OSError):
            self.ser.reset_input_buffer()  # bytes queued while nobody listened

    def close(self) -> None:
        with contextlib.suppress(serial.SerialException, OSError):
            self.ser.close()

    def read_available(self) -> bytes:
        """Whatever is waiting, b"" if nothing (never blocks).

        A tty in raw mode with VMIN = VTIME = 0 reports "no data" as a 0-byte
        read, so b"" alone is not EOF; :meth:`wait` tells a hang-up apart.
        """
        try:
            return os.read(self.fd, _CHUNK)
        except BlockingIOError:
            return b""

    def wait(self, timeout_s: float) -> int:
        """poll() for input; the revents (0 on timeout). POLLHUP: the other end
        closed (pty master gone, USB device removed)."""
        events = self._poll.poll(max(0.0, timeout_s) * 1e3)
        return events[0][1] if events else 0

    def read_after_wait(self, revents: int) -> bytes:
        """Read once :meth:`wait` said something happened; raise _Hangup if the
        port is gone (POLLHUP/POLLERR with nothing left to read).

        "Readable but 0 bytes" alone is *not* a hang-up: ttys (ptys under
        load, some USB serial drivers) report it spuriously — pyserial's
        "device reports readiness to read but returned no data" (pyserial
        issue #341). Only a long run of them counts, so a device that signals
        removal no other way is still noticed.
        """
        data = self.read_available()
        if data:
            self.empty_reads = 0
            return data
        if revents & _HANGUP:
            raise _Hangup("port hung up (device removed or closed by the rig)")
        self.empty_reads += 1
        if self.empty_reads >= _MAX_EMPTY_READS:
            raise _Hangup(f"port readable but returned no data {_MAX_EMPTY_READS} times")
        return b""

    def write(self, data: bytes) -> int:
        try:
            return os.write(self.fd, data)
        except BlockingIOError:
            return 0


def _port_message(path: str, exc: BaseException) -> str:
    text = str(exc)
    errno_ = getattr(exc, "errno", None)
    low = text.lower()
    if errno_ == 2 or "no such file" in low:
        why = "does not exist"
    elif errno_ in (11, 16) or "lock" in low or "busy" in low:
        why = "is busy (opened by another process)"
    elif errno_ == 13 or "permission" in low:
        why = "permission denied (is the user in the dialout group?)"
    elif "inappropriate ioctl" in low or errno_ == 25:
        why = "is not a serial device"
    else:
        why = text.splitlines()[0] if text else type(exc).__name__
    return f"serial port {path}: {why}"


# ----------------------------------------------------------------- driver
class SerialRig(Rig):
    """The real rig over a serial link (docs/serial-protocol.md §7)."""

    def __init__(
        self,
        port: str,
        limits: SafetyLimits | None = None,
        config: SerialRigConfig | None = None,
    ) -> None:
        super().__init__()
        self.port = port
        self.config = config if config is not None else SerialRigConfig()
        self.limits = limits if limits is not None else SafetyLimits()
        cfg = self.config
        self.frame_timeout_s = (
            cfg.frame_timeout_s if cfg.frame_timeout_s is not None else self.limits.comms_timeout_s
        )
        self.firmware: FirmwareInfo | None = None
        #: The firmware's own hard position limits, when it reports them
        #: (HARD_LIMITS at the handshake): the gateway's envelope and the LIMITS
        #: backstop never exceed them. None: not reported.
        self.hard_limits: Envelope | None = None
        #: Receive checks and their counters, I/O-free (hostlink.LinkReceiver).
        self.receiver = LinkReceiver(on_fault=self._log_fault)
        self._link: _Link | None = None
        self._decoder = Decoder()
        self._tx_seq = random.getrandbits(16)
        self._sensor_wire_seq = 0  # wire seq of the newest sensor frame (answered next)
        self._fresh = False  # a sensor frame was read since the last command
        self._last_sample = SensorSample(0, 0.0, 0, 0, 0.0, StatusBits.NONE)
        self._last_sent: Command = SAFE_COMMAND
        self._partial = False  # the previous write was cut short
        self._pending: deque[Frame] = deque()  # frames from other threads (limits)
        self._lock = threading.Lock()  # link transitions only, never the hot path
        self._stop = threading.Event()
        self._reconnector: threading.Thread | None = None
        self._connected = threading.Event()
        self.disconnect_reason = ""
        # the port side's counters (plain ints: read from other threads without locking)
        self.stale_reads = 0
        self.commands_sent = 0
        self.withheld_commands = 0
        self.tx_errors = 0
        self.disconnects = 0
        self.reconnects = 0

    # ------------------------------------------------------------ public API
    @property
    def connected(self) -> bool:
        return self._link is not None

    @property
    def limits_loaded(self) -> bool:
        """The firmware acknowledged the newest LIMITS frame (STATUS LIMITS_LOADED)."""
        return self.receiver.limits_loaded

    @property
    def firmware_status(self) -> StatusFrame | None:
        """Last STATUS frame from the firmware (fault code, flags, rx counters)."""
        return self.receiver.status

    @property
    def firmware_fault(self) -> FirmwareFault:
        st = self.firmware_status
        if st is None:
            return FirmwareFault.NONE
        try:
            return FirmwareFault(st.fault)
        except ValueError:
            return FirmwareFault.INTERNAL

    def wait_connected(self, timeout_s: float) -> bool:
        """Block until a (re)connected link is in use (tests, tools)."""
        return self._connected.wait(timeout_s)

    def link_counters(self) -> dict[str, int]:
        """Link counters for the websocket ``state`` message (``loop.comms``)."""
        d = self._decoder
        return {
            "connected": int(self._link is not None),
            "bytes_in": d.bytes_in,
            "crc_errors": d.crc_errors,
            "framing_errors": d.framing_errors,
            "oversize": d.oversize,
            "unknown_type": d.unknown_type,
            **self.receiver.counters(),
            "stale_reads": self.stale_reads,
            "commands_sent": self.commands_sent,
            "withheld_commands": self.withheld_commands,
            "tx_errors": self.tx_errors,
            "disconnects": self.disconnects,
            "reconnects": self.reconnects,
        }

    def send_limits(self, limits: SafetyLimits) -> None:
        """New firmware limits (e.g. the subject's ROM at session start).

        Thread-safe: while active the LIMITS frame goes out with the next
        command from the tick thread (one writer, one sequence counter);
        otherwise it is sent at ``activate()``. ``limits_loaded`` turns True
        when the firmware acknowledges it. Raises ValueError for limits the
        wire cannot carry. Update the engine's supervisor too
        (``engine.submit(SetLimits(limits))``): this only moves the backstop.
        """
        if self.firmware is not None:
            # Validate now, in the caller's thread (encode raises ValueError).
            encode(
                firmware_limits(
                    limits, self.firmware.gear_ratios, self.config, hard_limits=self.hard_limits
                )
            )
        self.limits = limits
        if self.config.frame_timeout_s is None:
            self.frame_timeout_s = limits.comms_timeout_s  # keep pace with the supervisor
        if self._state is RigState.ACTIVE:
            self.receiver.limits_loaded = False
            self._pending.append(
                firmware_limits(
                    limits, self.gear_ratios, self.config, 0, self._cpr(), self.hard_limits
                )
            )

    # ------------------------------------------------------------ lifecycle
    def _on_configure(self) -> None:
        self._stop.clear()
        link = _Link(self.port, self.config.baudrate)
        try:
            info = self._handshake(link, self._decoder)
            self._check_rig(info)
        except BaseException:
            link.close()
            raise
        self.firmware = info
        self.gear_ratios = info.gear_ratios
        if info.hard_limits is not None:
            self.hard_limits = info.hard_limits
        self._adopt(link)
        log.info(
            "serial rig %s: %s, protocol v%d, gear ratios %g:%g",
            self.port,
            info.firmware_id,
            info.protocol_version,
            *info.gear_ratios,
        )

    def _on_activate(self) -> None:
        link = self._link
        if link is None:
            raise SerialPortError(
                f"serial port {self.port}: not connected ({self.disconnect_reason})"
            )
        self._load_limits(link, self._decoder)
        # Frames consumed while waiting for the ack were never the engine's:
        # restart gap accounting instead of reporting them as lost.
        self.receiver.restart_gap_accounting()
        self._fresh = False

    def _on_deactivate(self) -> None:
        # A new HELLO disarms the firmware watchdog and forgets the limits,
        # so an inactive (monitoring) rig does not latch a watchdog fault.
        link = self._link
        self.receiver.limits_loaded = False
        self._pending.clear()
        if link is not None:
            try:
                self._handshake(link, self._decoder)
            except (HandshakeError, OSError) as exc:
                log.warning("serial rig %s: re-handshake on deactivate failed: %s", self.port, exc)
            self._after_handshake()

    def _on_finalize(self) -> None:
        self._stop.set()
        t = self._reconnector
        if t is not None and t is not threading.current_thread():
            t.join(timeout=self.config.handshake_timeout_s + self.config.backoff_max_s + 1.0)
        with self._lock:
            link, self._link = self._link, None
        self._connected.clear()
        if link is not None:
            link.close()

    # ------------------------------------------------------------ per tick
    def _read(self) -> SensorSample:
        link = self._link
        if link is None:
            return self._stale_wait()
        newest: SensorFrame | None = None
        deadline = 0.0
        receiver = self.receiver
        try:
            data = link.read_available()
            while True:
                if data:
                    frames = self._decoder.feed(data)
                    if frames:
                        newest = receiver.take(frames, newest)
                    if len(data) == _CHUNK:
                        data = link.read_available()  # more may wait: keep only the newest
                        continue
                if newest is not None:
                    break
                now = time.perf_counter()
                if deadline == 0.0:
                    deadline = now + self.frame_timeout_s
                remaining = deadline - now
                if remaining <= 0.0:
                    return self._stale()
                revents = link.wait(remaining)
                if not revents:
                    return self._stale()
                data = link.read_after_wait(revents)
        except OSError as exc:  # _Hangup included
            self._link_lost(link, str(exc) or type(exc).__name__)
            return self._stale()
        self._sensor_wire_seq = newest.seq
        self._fresh = True
        # SensorFrame.to_sample, minus the IntFlag construction per tick
        # (enum calls dominate the per-tick cost otherwise).
        f = newest
        st = f.status
        bits = _STATUS_CACHE.get(st)
        if bits is None:
            bits = _STATUS_CACHE[st] = StatusBits(st)
        if st & _TORQUE_BIT:
            t1: float | None = f.torque_1_mnm * 1e-3
            t2: float | None = f.torque_2_mnm * 1e-3
        else:
            t1 = t2 = None
        sample = SensorSample(
            receiver.sample_seq(f), f.t_us * 1e-6, f.counts_1, f.counts_2,
            f.current_ma * 1e-3, bits, t1, t2,
        )  # fmt: skip
        self._last_sample = sample
        return sample

    def _write(self, command: Command) -> Command:
        link = self._link
        if link is None:
            # Nothing reaches the rig; its watchdog has opened the relay.
            return SAFE_COMMAND
        if not self._fresh:
            # One command per sensor frame: after a stale read only a change
            # towards the safe state is worth sending at once.
            last = self._last_sent
            safer = (last.relay_closed and not command.relay_closed) or (
                last.bridge_enabled and not command.bridge_enabled
            )
            if not safer:
                self.withheld_commands += 1
                return last
        seq = self._next_seq()
        frame = CommandFrame.from_command(command, seq, self._sensor_wire_seq)
        out = encode(frame)
        pending = self._pending
        if pending:
            out = self._pending_bytes() + out
        if self._partial:
            out = b"\x00" + out  # terminate the fragment the last write left behind
        try:
            n = link.write(out)
        except OSError as exc:
            self._link_lost(link, f"write failed: {exc}")
            return SAFE_COMMAND
        self._partial = n != len(out)
        if self._partial:
            self.tx_errors += 1
        self._fresh = False
        self.commands_sent += 1
        self.receiver.command_sent(self._sensor_wire_seq, seq)
        # CommandFrame.to_command without IntFlag arithmetic (hot path).
        raw, flags = frame.duty, frame.flags
        applied = Command(
            raw / DUTY_SCALE, bool(flags & _BRIDGE), bool(flags & _RELAY), bool(flags & _CLEAR)
        )
        self._last_sent = applied
        return applied

    # ------------------------------------------------------------ internals
    def _cpr(self) -> int:
        return self.firmware.counts_per_rev if self.firmware is not None else COUNTS_PER_MOTOR_REV

    def _next_seq(self) -> int:
        seq = self._tx_seq
        self._tx_seq = (seq + 1) & _SEQ_MASK
        return seq

    def _pending_bytes(self) -> bytes:
        out = b""
        pending = self._pending
        while pending:
            f = pending.popleft()
            if isinstance(f, LimitsFrame):
                f = f._replace(seq=self._next_seq())
                self.receiver.limits_sent(f.seq)
            out += encode(f)
        return out

    def _stale(self) -> SensorSample:
        self.stale_reads += 1
        return self._last_sample

    def _stale_wait(self) -> SensorSample:
        # Link down: pace the loop at the frame timeout (no busy spin) and keep
        # reporting the last sample so the supervisor's comms check latches.
        self._connected.wait(self.frame_timeout_s)
        self._fresh = False
        return self._stale()

    def _log_fault(self, st: StatusFrame) -> None:
        log.warning(
            "serial rig %s: firmware fault %s (detail %d)",
            self.port,
            fault_name(st.fault),
            st.detail,
        )

    def _handshake(self, link: _Link, decoder: Decoder) -> FirmwareInfo:
        """HELLO every ``hello_retry_s`` until an ack with our nonce (§7.1)."""
        try:
            return self._handshake_io(link, decoder)
        except OSError as exc:
            raise HandshakeError(
                f"serial port {self.port}: I/O error in the handshake: {exc}"
            ) from None

    def _handshake_io(self, link: _Link, decoder: Decoder) -> FirmwareInfo:
        cfg = self.config
        decoder.reset()
        end = time.monotonic() + cfg.handshake_timeout_s
        while True:
            exchange = HelloExchange(self.port, random.getrandbits(32))
            link.write(exchange.request(self._next_seq()))
            retry = min(end, time.monotonic() + cfg.hello_retry_s)
            while True:
                remaining = retry - time.monotonic()
                if remaining <= 0.0:
                    break
                revents = link.wait(remaining)
                if not revents:
                    continue
                for f in decoder.feed(link.read_after_wait(revents)):
                    info = exchange.take(f)
                    if exchange.status is not None:
                        self.receiver.status = exchange.status
                    if info is not None:
                        return info
            if time.monotonic() >= end:
                raise HandshakeError(
                    f"serial rig {self.port}: no HELLO_ACK within {cfg.handshake_timeout_s:g} s "
                    "(is the rig powered and running protocol "
                    f"v{PROTOCOL_VERSION} firmware?)"
                )

    def _check_rig(self, info: FirmwareInfo) -> None:
        want = self.config.expect_gear_ratios
        if self.firmware is not None:
            want = self.firmware.gear_ratios  # a reconnect must find the same rig
        check_rig(self.port, info, want)

    def _load_limits(self, link: _Link, decoder: Decoder) -> None:
        """Send LIMITS and wait for the STATUS that acknowledges it."""
        try:
            self._load_limits_io(link, decoder)
        except OSError as exc:
            raise LimitsRejectedError(
                f"serial port {self.port}: I/O error loading limits: {exc}"
            ) from None

    def _load_limits_io(self, link: _Link, decoder: Decoder) -> None:
        frame = firmware_limits(
            self.limits,
            self.gear_ratios,
            self.config,
            self._next_seq(),
            self._cpr(),
            self.hard_limits,
        )
        exchange = LimitsExchange(self.port, frame, self.receiver.on_status)
        link.write(exchange.request())
        end = time.monotonic() + self.config.limits_ack_timeout_s
        while True:
            remaining = end - time.monotonic()
            if remaining <= 0.0:
                raise LimitsRejectedError(
                    f"serial rig {self.port}: no acknowledgement of the LIMITS frame within "
                    f"{self.config.limits_ack_timeout_s:g} s"
                )
            revents = link.wait(remaining)
            if not revents:
                continue
            for f in decoder.feed(link.read_after_wait(revents)):
                if exchange.take(f):
                    self.receiver.limits_loaded = True
                    return

    def _after_handshake(self) -> None:
        # New firmware session: its sequence numbers restart. Keep our sample
        # seq monotonic (the supervisor and the engine compare successive seqs).
        self.receiver.new_firmware_session()
        self._fresh = False
        self._partial = False

    def _adopt(self, link: _Link) -> None:
        self._after_handshake()
        with self._lock:
            self._link = link
        self._connected.set()

    def _link_lost(self, link: _Link, reason: str) -> None:
        with self._lock:
            if self._link is not link:
                return
            self._link = None
        self._connected.clear()
        link.close()
        self.disconnects += 1
        self.disconnect_reason = reason
        self._fresh = False
        log.error("serial rig %s: link lost (%s)", self.port, reason)
        if self.config.reconnect and not self._stop.is_set():
            t = self._reconnector
            if t is None or not t.is_alive():
                self._reconnector = threading.Thread(
                    target=self._reconnect_loop, name="serial-reconnect", daemon=True
                )
                self._reconnector.start()

    def _reconnect_loop(self) -> None:
        cfg = self.config
        backoff = Backoff(cfg.backoff_initial_s, 2.0, cfg.backoff_max_s)
        failures = 0
        while not self._stop.wait(backoff.delay_s(failures + 1)):
            try:
                link = _Link(self.port, cfg.baudrate)
            except SerialPortError as exc:
                log.debug("reconnect: %s", exc)
                failures += 1
                continue
            decoder = Decoder()
            try:
                info = self._handshake(link, decoder)
                self._check_rig(info)
                if self._state is RigState.ACTIVE:
                    self._pending.clear()  # superseded by the limits loaded here
                    self._load_limits(link, decoder)
            except (SerialRigError, OSError) as exc:
                link.close()
                log.warning("serial rig %s: reconnect failed: %s", self.port, exc)
                failures += 1
                continue
            if self._stop.is_set():
                link.close()
                return
            # Carry the handshake decoder's counters over by keeping ours and
            # dropping its buffer: frames that arrived meanwhile are old news.
            self._decoder.reset()
            self.reconnects += 1
            self._adopt(link)
            log.warning("serial rig %s: reconnected (%s)", self.port, info.firmware_id)
            return
