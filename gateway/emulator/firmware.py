"""Sans-I/O rig firmware: what the MCU does each millisecond (docs/serial-protocol.md §7).

:class:`Firmware` owns a :class:`~gateway.rig.sim.SimRig` (the physics) and
one call of :meth:`Firmware.step` is one firmware period: sample, send SENSOR,
then apply the newest valid COMMAND received since the previous sample. Bytes
and a wall-clock reading go in, frames come out — no file descriptors, no
sleeping — so the pty shell (:mod:`gateway.emulator.shell`) stays thin and the
safety logic is unit-testable with byte strings.

It enforces its OWN safety, independently of the host (SPEC §3, defence in
depth): the command watchdog (no valid command for ``watchdog_ms`` → relay
open, bridge off, latched ``WATCHDOG``), and the LIMITS frame's position,
current and acceleration limits. Latches clear only on a COMMAND with
``CLEAR_FAULT`` and both outputs off, once the cause is gone, or on a new HELLO.

Firmware time is the period count (``t_us = ticks · 1000``): if the emulator
process itself is descheduled, its clock pauses with it, exactly as a stalled
MCU's would. A host stall therefore trips the watchdog after exactly
``watchdog_ms`` periods, while an emulator stall cannot (the host's own comms
check catches that one).
"""

from __future__ import annotations

from typing import Any

from gateway.rig.base import SAFE_COMMAND, Command, RigState, SensorSample, StatusBits
from gateway.rig.serial.codec import (
    PROTOCOL_VERSION,
    SEQ_MODULUS,
    CommandFlags,
    CommandFrame,
    Decoder,
    FirmwareFault,
    Frame,
    HardLimitsFrame,
    HelloAckFrame,
    HelloFrame,
    LimitsFrame,
    SensorFrame,
    SequenceTracker,
    StatusFlags,
    StatusFrame,
)
from gateway.rig.sim.rig import SimRig

__all__ = ["Firmware", "FirmwareEvent"]

_SEQ_MASK = SEQ_MODULUS - 1
_RESERVED_FLAGS = 0xFF & ~int(
    CommandFlags.BRIDGE_ENABLE | CommandFlags.RELAY_CLOSE | CommandFlags.CLEAR_FAULT
)
_LATCH_BITS = StatusBits.FIRMWARE_FAULT | StatusBits.WATCHDOG_EXPIRED
_OUTPUT_BITS = int(StatusBits.RELAY_CLOSED | StatusBits.BRIDGE_ENABLED)

#: A JSON-able event for the shell to print: {"event": kind, ...}.
FirmwareEvent = dict[str, Any]


class Firmware:
    """One rig's firmware around a simulated rig (see the module docstring)."""

    def __init__(
        self,
        rig: SimRig,
        *,
        firmware_id: str = "duet-emu 1.0.0",
        protocol_version: int = PROTOCOL_VERSION,
        heartbeat_ms: int = 100,
        accel_window: int = 10,
        hard_limits_counts: tuple[int, int, int, int] | None = None,
    ) -> None:
        """``hard_limits_counts``: (min 1, max 1, min 2, max 2) motor counts, the
        firmware's own hard position limits: reported before each HELLO_ACK
        (HARD_LIMITS) and enforced on every LIMITS frame. None: none reported."""
        if rig.state is RigState.UNCONFIGURED:
            rig.configure()
        if rig.state is RigState.INACTIVE:
            rig.activate()
        self.rig = rig
        self.firmware_id = firmware_id
        self.protocol_version = protocol_version
        self.heartbeat_ms = heartbeat_ms
        self.hard_limits_counts = hard_limits_counts
        self.torque_channels = 3 if rig.params.torque_channels else 0
        self.decoder = Decoder()
        self.events: list[FirmwareEvent] = []
        self.ticks = 0  # firmware periods since boot (= firmware ms)
        self._w = accel_window
        n = 2 * accel_window + 1
        self._hist_1 = [0] * n
        self._hist_2 = [0] * n
        self._hist_n = 0
        # counters that survive HELLO (the emulator's own log)
        self.watchdog_trips = 0
        self.unsafe_requests_while_latched = 0
        self.outputs_on_while_latched = 0
        self.hellos = 0
        self._reset_session()
        self.handshake_done = False
        self.estop_pressed = False

    # ------------------------------------------------------------ session
    def _reset_session(self) -> None:
        """Everything a HELLO resets (§7.1): outputs off, no limits, no latch,
        counters and sequence numbers from zero."""
        self.limits: LimitsFrame | None = None
        self.armed = False
        self.fault = FirmwareFault.NONE
        self.fault_detail = 0
        self.fault_tick = 0
        self.command: Command = SAFE_COMMAND  # the held (newest valid) command
        self.applied: Command = SAFE_COMMAND
        self.applied_cmd_seq = 0
        self.last_cmd_tick = self.ticks
        self.last_cmd_wall_s: float | None = None
        self.cmd_tracker = SequenceTracker()
        self.rx_crc_base = self.decoder.crc_errors
        self.rx_framing_base = self._framing()
        self.late_commands = 0
        self.bad_flags = 0
        self.commands = 0
        self._seq = 0
        # seqs of the newest SENSOR sent and the one before (a command answering
        # the one before is on time: it arrived within its period)
        self._sensor_seq = -1
        self._sensor_prev = -1
        self._last_report: tuple[int, int, int] | None = None
        self._last_status_tick = self.ticks
        self._sample: SensorSample | None = None

    def _framing(self) -> int:
        d = self.decoder
        return d.framing_errors + d.oversize + d.unknown_type

    def _next_seq(self) -> int:
        s = self._seq
        self._seq = (s + 1) & _SEQ_MASK
        return s

    @property
    def t_us(self) -> int:
        return self.ticks * 1000

    @property
    def flags(self) -> int:
        f = 0
        if self.handshake_done:
            f |= StatusFlags.HANDSHAKE_DONE
        if self.limits is not None:
            f |= StatusFlags.LIMITS_LOADED
        if self.armed:
            f |= StatusFlags.WATCHDOG_ARMED
        return int(f)

    def status_bits(self) -> int:
        bits = 0 if self._sample is None else int(self._sample.status)
        if self.fault != FirmwareFault.NONE:
            bits |= int(StatusBits.FIRMWARE_FAULT)
            if self.fault == FirmwareFault.WATCHDOG:
                bits |= int(StatusBits.WATCHDOG_EXPIRED)
        if self.estop_pressed:
            bits |= int(StatusBits.ESTOP_BUTTON)
        return bits

    def status_frame(self, ack_seq: int | None = None) -> StatusFrame:
        d = self.decoder
        return StatusFrame(
            self._next_seq(),
            self.t_us,
            self.status_bits(),
            int(self.fault),
            self.flags,
            self.applied_cmd_seq if ack_seq is None else ack_seq,
            self.fault_detail,
            (d.crc_errors - self.rx_crc_base) & _SEQ_MASK,
            (self._framing() - self.rx_framing_base) & _SEQ_MASK,
            self.cmd_tracker.lost & _SEQ_MASK,
        )

    def snapshot(self) -> dict[str, Any]:
        """State for the shell's ``status`` reply and the tests."""
        rig_status = 0 if self._sample is None else int(self._sample.status)
        return {
            "ticks": self.ticks,
            "handshake_done": self.handshake_done,
            "limits_loaded": self.limits is not None,
            "armed": self.armed,
            "fault": self.fault.name,
            "fault_detail": self.fault_detail,
            "relay_closed": bool(self.applied.relay_closed),
            "bridge_enabled": bool(self.applied.bridge_enabled),
            "status_bits": self.status_bits(),
            "rig_output_bits": rig_status & _OUTPUT_BITS,
            "commands": self.commands,
            "late_commands": self.late_commands,
            "bad_flags": self.bad_flags,
            "rx_crc_errors": self.decoder.crc_errors - self.rx_crc_base,
            "rx_framing_errors": self._framing() - self.rx_framing_base,
            "rx_seq_gaps": self.cmd_tracker.gaps,
            "rx_lost": self.cmd_tracker.lost,
            "watchdog_trips": self.watchdog_trips,
            "unsafe_requests_while_latched": self.unsafe_requests_while_latched,
            "outputs_on_while_latched": self.outputs_on_while_latched,
            "hellos": self.hellos,
            "estop_pressed": self.estop_pressed,
            "theta_1_rad": self.rig.physics.theta_1,
            "theta_2_rad": self.rig.physics.theta_2,
        }

    # ------------------------------------------------------------ faults
    def _latch(self, code: FirmwareFault, detail: int, **extra: Any) -> None:
        if self.fault != FirmwareFault.NONE:
            return  # first cause wins; later ones are effects
        before = self.applied
        self.fault = code
        self.fault_detail = int(detail)
        self.fault_tick = self.ticks
        # Outputs off now, not at the next step: the relay opens in this period.
        self.command = SAFE_COMMAND
        if code == FirmwareFault.WATCHDOG:
            self.watchdog_trips += 1
        self.events.append(
            {
                "event": "fault",
                "fault": code.name,
                "detail": int(detail),
                "tick": self.ticks,
                "relay_closed_before": bool(before.relay_closed),
                "bridge_enabled_before": bool(before.bridge_enabled),
                **extra,
            }
        )

    def _cause_gone(self) -> bool:
        code = self.fault
        lim = self.limits
        s = self._sample
        if code in (FirmwareFault.WATCHDOG, FirmwareFault.INTERNAL):
            return True
        if code in (FirmwareFault.NO_LIMITS, FirmwareFault.BAD_LIMITS):
            return lim is not None
        if code == FirmwareFault.ESTOP_BUTTON:
            return not self.estop_pressed
        if lim is None or s is None:
            return True
        if code == FirmwareFault.POSITION_LIMIT_1:
            return lim.pos_min_1 <= s.counts_1 <= lim.pos_max_1
        if code == FirmwareFault.POSITION_LIMIT_2:
            return lim.pos_min_2 <= s.counts_2 <= lim.pos_max_2
        if code == FirmwareFault.OVERCURRENT:
            return abs(s.loop_current_a) * 1e3 <= lim.current_limit_ma
        if code in (FirmwareFault.ACCEL_LIMIT_1, FirmwareFault.ACCEL_LIMIT_2):
            a1, a2 = self._accel()
            return abs(a1) <= lim.accel_limit_1 and abs(a2) <= lim.accel_limit_2
        return True

    def _accel(self) -> tuple[float, float]:
        """Acceleration (counts/s²) from two successive velocity windows of
        ``accel_window`` ms: differencing raw counts at 1 kHz would quantise
        it to 10⁶ counts/s² per count (SPEC §3)."""
        w = self._w
        n = len(self._hist_1)
        if self._hist_n < n:
            return 0.0, 0.0
        i = self._hist_n % n
        k = i - 1  # newest
        h = 1e-3 * w
        out = []
        for hist in (self._hist_1, self._hist_2):
            c0, c1, c2 = hist[k % n], hist[(k - w) % n], hist[(k - 2 * w) % n]
            out.append(((c0 - c1) - (c1 - c2)) / (h * h))
        return out[0], out[1]

    def _check_limits(self, s: SensorSample) -> None:
        lim = self.limits
        if self.estop_pressed:
            self._latch(FirmwareFault.ESTOP_BUTTON, 0)
        if lim is None:
            return
        if not lim.pos_min_1 <= s.counts_1 <= lim.pos_max_1:
            self._latch(FirmwareFault.POSITION_LIMIT_1, s.counts_1)
        elif not lim.pos_min_2 <= s.counts_2 <= lim.pos_max_2:
            self._latch(FirmwareFault.POSITION_LIMIT_2, s.counts_2)
        ma = s.loop_current_a * 1e3
        if abs(ma) > lim.current_limit_ma:
            self._latch(FirmwareFault.OVERCURRENT, round(ma))
        a1, a2 = self._accel()
        if abs(a1) > lim.accel_limit_1:
            self._latch(FirmwareFault.ACCEL_LIMIT_1, round(a1))
        elif abs(a2) > lim.accel_limit_2:
            self._latch(FirmwareFault.ACCEL_LIMIT_2, round(a2))

    # ------------------------------------------------------------ the period
    def step(self, rx: bytes, wall_s: float) -> list[Frame]:
        """One firmware period: sample → SENSOR → apply the newest valid command.

        ``rx``: bytes received since the previous period. ``wall_s``: host
        monotonic time, used only to report watchdog timing in wall-clock ms.
        Returns the frames to transmit, in order.
        """
        out: list[Frame] = []
        self.ticks += 1
        rig = self.rig
        s = rig.read()
        self._sample = s
        n = len(self._hist_1)
        j = self._hist_n % n
        self._hist_1[j] = s.counts_1
        self._hist_2[j] = s.counts_2
        self._hist_n += 1
        if self.handshake_done:
            self._check_limits(s)
            self._sensor_prev = self._sensor_seq
            self._sensor_seq = self._seq
            out.append(
                SensorFrame(
                    self._next_seq(),
                    self.t_us,
                    s.counts_1,
                    s.counts_2,
                    _sat16(s.loop_current_a * 1e3),
                    _sat16((s.torque_1_nm or 0.0) * 1e3),
                    _sat16((s.torque_2_nm or 0.0) * 1e3),
                    self.status_bits(),
                    self.applied_cmd_seq,
                )
            )
        newest: CommandFrame | None = None
        if rx:
            for f in self.decoder.feed(rx):
                newest = self._on_frame(f, wall_s, out, newest)
        if newest is not None:
            self._on_command(newest, out)
        # Watchdog (§7.3): armed by the first valid command after LIMITS.
        if self.armed and self.fault == FirmwareFault.NONE:
            gap = self.ticks - self.last_cmd_tick
            if gap >= self.limits_watchdog_ms():
                wall_ms = (
                    None
                    if self.last_cmd_wall_s is None
                    else round((wall_s - self.last_cmd_wall_s) * 1e3, 3)
                )
                self._latch(
                    FirmwareFault.WATCHDOG,
                    gap,
                    ms_since_last_command=gap,
                    wall_ms_since_last_command=wall_ms,
                    watchdog_ms=self.limits_watchdog_ms(),
                )
        if self.fault != FirmwareFault.NONE or self.limits is None:
            cmd = SAFE_COMMAND
        else:
            cmd = self.command
        self.applied = rig.write(cmd)
        if self.fault != FirmwareFault.NONE and (
            self.applied.relay_closed or self.applied.bridge_enabled
        ):
            self.outputs_on_while_latched += 1  # must never happen
        self._maybe_report(out)
        return out

    def limits_watchdog_ms(self) -> int:
        return self.limits.watchdog_ms if self.limits is not None else 5

    def _maybe_report(self, out: list[Frame]) -> None:
        if not self.handshake_done:
            return
        key = (self.status_bits() & int(_LATCH_BITS), int(self.fault), self.flags)
        due = self.ticks - self._last_status_tick >= self.heartbeat_ms
        if key != self._last_report or due:
            out.append(self.status_frame())
            self._last_report = key
            self._last_status_tick = self.ticks

    def _on_frame(
        self, f: Frame, wall_s: float, out: list[Frame], newest: CommandFrame | None
    ) -> CommandFrame | None:
        t = type(f)
        if t is HelloFrame:
            assert isinstance(f, HelloFrame)
            self._on_hello(f, out)
            self.cmd_tracker.update(f.seq)
            return None  # commands before the HELLO belong to the old session
        if not self.handshake_done or t not in (CommandFrame, LimitsFrame):
            return newest  # before HELLO, or rig → host types echoed back: ignore
        # The host has one sequence counter for all its frames (§4).
        if self.cmd_tracker.update(f.seq) < 0:
            return newest  # duplicate or stale: never acted on, no watchdog feed
        if t is LimitsFrame:
            assert isinstance(f, LimitsFrame)
            self._on_limits(f, out)
            return newest
        if t is CommandFrame:
            assert isinstance(f, CommandFrame)
            if f.flags & _RESERVED_FLAGS:
                self.bad_flags += 1
                return newest
            self.commands += 1
            self.last_cmd_tick = self.ticks
            self.last_cmd_wall_s = wall_s
            if self.limits is not None:
                self.armed = True
            # The command answering the frame sent this period is on time; one
            # answering an older frame missed its period.
            prev = self._sensor_prev
            if prev >= 0 and 0 < ((prev - f.sensor_seq) & _SEQ_MASK) < SEQ_MODULUS // 2:
                self.late_commands += 1
            return f
        return newest

    def _on_hello(self, f: HelloFrame, out: list[Frame]) -> None:
        self.hellos += 1
        self._reset_session()
        accepted = f.protocol_version == self.protocol_version
        self.handshake_done = accepted
        n1, n2 = self.rig.gear_ratios
        if accepted and self.hard_limits_counts is not None:
            # Before the ack, so the host has them when its handshake returns.
            out.append(HardLimitsFrame(self._next_seq(), f.nonce, *self.hard_limits_counts))
        out.append(
            HelloAckFrame(
                self._next_seq(),
                self.protocol_version,
                f.nonce,
                self.firmware_id,
                float(n1),
                float(n2),
                torque_channels=self.torque_channels,
                accepted=accepted,
            )
        )
        if not accepted:
            self.fault = FirmwareFault.VERSION_MISMATCH
        out.append(self.status_frame(ack_seq=f.seq))
        self._last_report = (
            self.status_bits() & int(_LATCH_BITS),
            int(self.fault),
            self.flags,
        )
        self.events.append({"event": "hello", "accepted": accepted, "version": f.protocol_version})

    def _on_limits(self, f: LimitsFrame, out: list[Frame]) -> None:
        ok = (
            f.pos_min_1 < f.pos_max_1
            and f.pos_min_2 < f.pos_max_2
            and f.current_limit_ma > 0
            and f.accel_limit_1 > 0
            and f.accel_limit_2 > 0
            and 1 <= f.watchdog_ms <= 100
        )
        hard = self.hard_limits_counts
        if hard is not None and ok:
            # Never beyond the firmware's own hard limits, whatever the host says.
            ok = (
                f.pos_min_1 >= hard[0]
                and f.pos_max_1 <= hard[1]
                and f.pos_min_2 >= hard[2]
                and f.pos_max_2 <= hard[3]
            )
        if ok:
            self.limits = f
        else:
            self.limits = None
            self.armed = False
            self._latch(FirmwareFault.BAD_LIMITS, 0)
        out.append(self.status_frame(ack_seq=f.seq))
        self._last_report = (
            self.status_bits() & int(_LATCH_BITS),
            int(self.fault),
            self.flags,
        )
        self.events.append({"event": "limits", "loaded": ok, **f._asdict()})

    def _on_command(self, f: CommandFrame, out: list[Frame]) -> None:
        cmd = f.to_command()
        wants_outputs = cmd.relay_closed or cmd.bridge_enabled
        if self.fault != FirmwareFault.NONE:
            if wants_outputs:
                self.unsafe_requests_while_latched += 1
            elif cmd.clear_fault:
                if self._cause_gone():
                    old = self.fault
                    self.fault = FirmwareFault.NONE
                    self.fault_detail = 0
                    self.events.append({"event": "cleared", "fault": old.name, "tick": self.ticks})
                out.append(self.status_frame(ack_seq=f.seq))
            self.applied_cmd_seq = f.seq
            self.command = SAFE_COMMAND
            return
        if wants_outputs and self.limits is None:
            self._latch(FirmwareFault.NO_LIMITS, 0)
            self.applied_cmd_seq = f.seq
            return
        if cmd.clear_fault:
            out.append(self.status_frame(ack_seq=f.seq))
        self.command = Command(cmd.duty, cmd.bridge_enabled, cmd.relay_closed)
        self.applied_cmd_seq = f.seq

    # ------------------------------------------------------------ buttons
    def set_estop(self, pressed: bool) -> None:
        """The hardware e-stop button (live bit; latches ESTOP_BUTTON)."""
        self.estop_pressed = pressed


def _sat16(x: float) -> int:
    if x != x:
        return 0
    if x >= 32767:
        return 32767
    if x <= -32768:
        return -32768
    return round(x)
