"""Safety supervisor ([LI] §3.3.1, [LI13] §II–III, SPEC §3).

Checked every tick *before* the command leaves the host: any trip replaces
the requested command by ``SAFE_COMMAND`` (relay open — the two motors are
disconnected from each other — and bridge disabled: both handles go free) in
the same tick, and latches a :class:`Fault` with a human-readable reason.

Limits (all configurable, :class:`SafetyLimits`):

==================  ====================================  =====================
fault code          condition                             default
==================  ====================================  =====================
position            θ1 or θ2 outside the subject's ROM,   per subject (see below)
                    or its coasting stop beyond ROM+1°
current             |loop current| > limit                3 A ([LI] Table III)
acceleration        |dω/dt| of either terminal > limit    500 °/s² ([LI13] §III)
gap                 |θ1 − θ2| > limit while coupled       10° (our choice)
comms               no fresh rig frame for > timeout      3 ms (our choice)
estop               UI, keyboard or hardware button       always
firmware            firmware fault / watchdog status bit  always
==================  ====================================  =====================

Our choices where the spec is silent:

* The gap and acceleration limits apply only while the loop is requested
  closed (relay closed): with the relay open the handles are free, may
  legitimately be apart, and a brisk free arm motion is no hazard (it would
  only latch nuisance faults during rests). Position, current, comms, e-stop
  and firmware limits apply whatever the requested command.
* Comms loss is checked only for device-clocked rigs (``check_comms=True``).
  A self-clocked simulator has no link to lose; a VM stall there is an
  overrun for the loop to count, not a fault (SPEC §3).
* Reset (``request_reset``) is accepted only while both |ω| are below
  ``rest_speed_rad_s``, both terminals are inside their position limits, the
  gap is within limit, the current is below limit, no e-stop button is
  pressed and the comms are fresh. A firmware-side latch is cleared by
  sending ``clear_fault`` in the safe state until the status bits clear
  (at most ``firmware_clear_timeout_s``, else the fault latches again).
* A non-finite duty request (a controller bug) trips as ``invalid_command``;
  a finite duty outside [−1, 1] is clamped.
* Faults latch: the first stays ``fault`` until a reset. While it is latched
  the conditions that do not follow from the trip — e-stop (UI or button),
  firmware fault, firmware watchdog, comms loss — are still watched, and each
  one that *starts* is appended to ``faults`` so it is reported and recorded
  too (issue 12). Position, acceleration, gap and current are not: with both
  handles free they are effects of the trip.

Hot path: ``check_tick`` takes plain floats and returns either the request
itself, ``SAFE_COMMAND`` or (rarely) a clamped copy, so it allocates nothing
on the normal path.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from pydantic import BaseModel, ConfigDict, Field, model_validator

from gateway.rig.base import SAFE_COMMAND, Command, SensorSample, StatusBits
from training.envelope import DEFAULT_RIG_MAX_DEG, DEFAULT_RIG_MIN_DEG, Envelope

__all__ = [
    "CLEAR_FAULT_COMMAND",
    "Estimates",
    "Fault",
    "FaultCode",
    "SafetyLimits",
    "SafetySupervisor",
]

#: Safe state plus the request to clear a firmware latch.
CLEAR_FAULT_COMMAND = Command(duty=0.0, bridge_enabled=False, relay_closed=False, clear_fault=True)

_FIRMWARE_BITS = int(StatusBits.FIRMWARE_FAULT | StatusBits.WATCHDOG_EXPIRED)
_ESTOP_BIT = int(StatusBits.ESTOP_BUTTON)
_WATCHDOG_BIT = int(StatusBits.WATCHDOG_EXPIRED)

# Conditions watched while a fault is latched: the status word's e-stop and
# firmware bits as they are, plus one bit (outside the status word) for comms.
_W_STATUS = _ESTOP_BIT | _FIRMWARE_BITS
_W_COMMS = 1 << 16

#: Faults kept per latch (the latched one and those reported after it); a
#: condition is reported when it *starts*, so this is only a runaway guard.
MAX_FAULTS = 64


class FaultCode(enum.IntEnum):
    """Why the supervisor tripped; the integer goes into the 1 kHz record."""

    NONE = 0
    POSITION = 1
    CURRENT = 2
    ACCELERATION = 3
    GAP = 4
    COMMS = 5
    ESTOP = 6
    FIRMWARE = 7
    INVALID_COMMAND = 8

    @property
    def label(self) -> str:
        return self.name.lower()


@dataclass(frozen=True, slots=True)
class Fault:
    """A latched trip: what, when (engine time), and the measured values."""

    reason: str
    code: FaultCode
    t_s: float
    detail: str = ""


class Estimates:
    """Per-tick estimated state of both terminals (SI), mutated in place.

    The engine owns one instance and overwrites it every tick, so passing it
    around allocates nothing.
    """

    __slots__ = ("accel_1", "accel_2", "omega_1", "omega_2", "theta_1", "theta_2")

    def __init__(
        self,
        theta_1: float = 0.0,
        omega_1: float = 0.0,
        accel_1: float = 0.0,
        theta_2: float = 0.0,
        omega_2: float = 0.0,
        accel_2: float = 0.0,
    ) -> None:
        self.theta_1 = theta_1
        self.omega_1 = omega_1
        self.accel_1 = accel_1
        self.theta_2 = theta_2
        self.omega_2 = omega_2
        self.accel_2 = accel_2


class SafetyLimits(BaseModel):
    """Every SPEC §3 limit, SI units. Invalid limits raise naming the field."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    # Defaults: the rig's default hard limits (training.envelope, one
    # definition). A session only ever narrows them (with_envelope).
    theta_1_min_rad: float = Field(
        math.radians(DEFAULT_RIG_MIN_DEG), description="terminal 1 lower limit"
    )
    theta_1_max_rad: float = Field(
        math.radians(DEFAULT_RIG_MAX_DEG), description="terminal 1 upper limit"
    )
    theta_2_min_rad: float = Field(
        math.radians(DEFAULT_RIG_MIN_DEG), description="terminal 2 lower limit"
    )
    theta_2_max_rad: float = Field(
        math.radians(DEFAULT_RIG_MAX_DEG), description="terminal 2 upper limit"
    )
    current_max_a: float = Field(3.0, gt=0.0, description="loop current, [LI] Table III bridge")
    accel_max_rad_s2: float = Field(
        math.radians(500.0), gt=0.0, description="terminal acceleration, [LI13] §III"
    )
    gap_max_rad: float = Field(math.radians(10.0), gt=0.0, description="|θ1 − θ2|, our choice")
    comms_timeout_s: float = Field(3e-3, gt=0.0, description="no fresh frame, our choice")
    rest_speed_rad_s: float = Field(
        math.radians(3.0), gt=0.0, description="|ω| below which a handle is at rest (reset)"
    )
    stop_decel_rad_s2: float = Field(
        3.5,
        ge=0.0,
        description=(
            "deceleration a free terminal is assumed to coast down with after a trip "
            "(friction only; ≈3.7 rad/s² for 66:1 with a forearm in the simulator). "
            "The position limit trips when the predicted stop θ + ω|ω|/(2a) would lie "
            "more than stop_margin_rad past the limit. 0 disables (plain θ limit). Our choice."
        ),
    )
    stop_margin_rad: float = Field(
        math.radians(1.0), ge=0.0, description="allowed predicted overtravel, our choice"
    )
    firmware_clear_timeout_s: float = Field(
        0.05, gt=0.0, description="how long a firmware latch may take to clear after reset"
    )

    @model_validator(mode="after")
    def _ranges_ordered(self) -> SafetyLimits:
        for side in (1, 2):
            lo = getattr(self, f"theta_{side}_min_rad")
            hi = getattr(self, f"theta_{side}_max_rad")
            if not (math.isfinite(lo) and math.isfinite(hi)):
                raise ValueError(f"theta_{side}_min_rad/theta_{side}_max_rad must be finite")
            if lo >= hi:
                raise ValueError(
                    f"theta_{side}_min_rad ({lo}) must be < theta_{side}_max_rad ({hi})"
                )
        return self

    @property
    def envelope(self) -> Envelope:
        """The position limits as an :class:`~training.envelope.Envelope`."""
        return Envelope(
            self.theta_1_min_rad, self.theta_1_max_rad, self.theta_2_min_rad, self.theta_2_max_rad
        )

    def with_envelope(self, envelope: Envelope) -> SafetyLimits:
        """These limits with the position limits replaced by ``envelope``.

        Only pass an envelope computed by :func:`training.envelope.effective_envelope`
        (or intersected with this one): this method does not narrow by itself.
        """
        return SafetyLimits(**{**self.model_dump(), **envelope.to_rad()})

    @classmethod
    def from_rom_deg(cls, min_deg: float, max_deg: float, **overrides: float) -> SafetyLimits:
        """Both terminals limited to one subject ROM given in degrees."""
        lo, hi = math.radians(min_deg), math.radians(max_deg)
        return cls(
            theta_1_min_rad=lo,
            theta_1_max_rad=hi,
            theta_2_min_rad=lo,
            theta_2_max_rad=hi,
            **overrides,
        )


def _firmware_reason(status: int) -> str:
    # FIRMWARE_FAULT is set for every firmware latch; the watchdog bit says which.
    return "firmware watchdog" if status & _WATCHDOG_BIT else "firmware fault"


def _range_detail(name: str, value: float, lo: float, hi: float) -> str:
    return (
        f"{name}={math.degrees(value):.2f}° not in "
        f"[{math.degrees(lo):.1f}, {math.degrees(hi):.1f}]°"
    )


class SafetySupervisor:
    """Per-tick gate between the controller and the rig (SPEC §3).

    ``check``/``check_tick`` return the command allowed to leave: the request
    while healthy, ``SAFE_COMMAND`` from the tick a limit is crossed onwards
    (latched), ``CLEAR_FAULT_COMMAND`` while a firmware latch is being cleared.
    """

    __slots__ = (
        "_accel_max",
        "_clear_deadline",
        "_clearing",
        "_comms",
        "_comms_limit",
        "_current_max",
        "_estop_source",
        "_gap_max",
        "_half_inv_decel",
        "_last_fresh_s",
        "_last_seq",
        "_stop_margin",
        "_t1_hi",
        "_t1_lo",
        "_t2_hi",
        "_t2_lo",
        "_watched",
        "fault",
        "faults",
        "last_refusal",
        "limits",
        "trips",
    )

    def __init__(self, limits: SafetyLimits | None = None, *, check_comms: bool = False) -> None:
        self.set_limits(limits if limits is not None else SafetyLimits())
        self._comms = check_comms
        self.fault: Fault | None = None
        #: Every fault since the last reset, in order: ``faults[0]`` is the latched
        #: one (the cause); later ones were reported while it stayed latched.
        #: Appended by the tick thread only; a reset replaces the list.
        self.faults: list[Fault] = []
        self._watched = 0  # conditions asserted while latched (_W_* bits)
        self.last_refusal = ""
        self.trips = 0
        self._estop_source: str | None = None
        self._last_seq: int | None = None
        self._last_fresh_s = 0.0
        self._clearing = False
        self._clear_deadline = 0.0

    # ------------------------------------------------------------ configure
    @property
    def check_comms(self) -> bool:
        return self._comms

    def set_limits(self, limits: SafetyLimits) -> None:
        """New limits (e.g. the subject's ROM at session start); effective next tick."""
        self.limits = limits
        # Plain float copies: the per-tick path reads slots, not model fields.
        self._t1_lo, self._t1_hi = limits.theta_1_min_rad, limits.theta_1_max_rad
        self._t2_lo, self._t2_hi = limits.theta_2_min_rad, limits.theta_2_max_rad
        self._current_max = limits.current_max_a
        self._accel_max = limits.accel_max_rad_s2
        self._gap_max = limits.gap_max_rad
        a = limits.stop_decel_rad_s2
        self._half_inv_decel = 0.5 / a if a > 0.0 else 0.0
        self._stop_margin = limits.stop_margin_rad
        # 1 ns of slack so that "exactly 3 ms" computed in floats is not "> 3 ms".
        self._comms_limit = limits.comms_timeout_s + 1e-9

    @property
    def tripped(self) -> bool:
        return self.fault is not None

    # ------------------------------------------------------------ requests
    def estop(self, source: str = "ui") -> None:
        """Request an emergency stop; it trips at the next check (same tick)."""
        self._estop_source = source

    def trip(self, now_s: float, code: FaultCode, reason: str, detail: str = "") -> None:
        """Latch a fault, or report one while another is latched.

        The first fault stays latched (it is the cause, and what a reset
        clears); a later one is appended to :attr:`faults` so it is still sent
        and recorded (issue 12: a link lost under a latched watchdog fault went
        unreported).
        """
        self.trips += 1
        fault = Fault(reason=reason, code=code, t_s=now_s, detail=detail)
        if self.fault is None:
            self.fault = fault
            self.faults = [fault]
            # What is asserted now is not news on the next tick: check_tick
            # sets it for the causes it watches (button, firmware, comms).
            self._watched = 0
        elif len(self.faults) < MAX_FAULTS:
            self.faults.append(fault)
        self._clearing = False

    def request_reset(self, now_s: float, est: Estimates, sample: SensorSample) -> bool:
        """Therapist reset: accepted only at rest inside the limits (SPEC §3).

        On refusal ``last_refusal`` says why. Returns True if no fault remains.
        """
        if self.fault is None and self._estop_source is None:
            self.last_refusal = ""
            return True
        why = self._reset_blocker(now_s, est, sample)
        if why:
            self.last_refusal = why
            return False
        self.last_refusal = ""
        self.fault = None
        self.faults = []
        self._watched = 0
        self._estop_source = None
        if int(sample.status) & _FIRMWARE_BITS:
            self._clearing = True
            self._clear_deadline = now_s + self.limits.firmware_clear_timeout_s
        return True

    def _reset_blocker(self, now_s: float, est: Estimates, sample: SensorSample) -> str:
        lim = self.limits
        rest = lim.rest_speed_rad_s
        if abs(est.omega_1) >= rest or abs(est.omega_2) >= rest:
            return (
                f"handles moving (|ω1|={math.degrees(abs(est.omega_1)):.1f}°/s, "
                f"|ω2|={math.degrees(abs(est.omega_2)):.1f}°/s; rest < "
                f"{math.degrees(rest):.1f}°/s)"
            )
        if not lim.theta_1_min_rad <= est.theta_1 <= lim.theta_1_max_rad:
            return f"terminal 1 outside its limits ({math.degrees(est.theta_1):.1f}°)"
        if not lim.theta_2_min_rad <= est.theta_2 <= lim.theta_2_max_rad:
            return f"terminal 2 outside its limits ({math.degrees(est.theta_2):.1f}°)"
        if abs(est.theta_1 - est.theta_2) > lim.gap_max_rad:
            return (
                f"handles {math.degrees(abs(est.theta_1 - est.theta_2)):.1f}° apart "
                f"(limit {math.degrees(lim.gap_max_rad):.1f}°)"
            )
        if abs(sample.loop_current_a) > lim.current_max_a:
            return f"loop current {sample.loop_current_a:.2f} A above limit"
        if int(sample.status) & _ESTOP_BIT:
            return "hardware e-stop button still pressed"
        if self._comms and now_s - self._last_fresh_s > self._comms_limit:
            return "no fresh rig frame"
        return ""

    # ------------------------------------------------------------ per tick
    def check(
        self, now_s: float, est: Estimates, sample: SensorSample, requested: Command
    ) -> Command:
        """Gate ``requested`` against every limit; see ``check_tick``."""
        return self.check_tick(
            now_s,
            est.theta_1,
            est.omega_1,
            est.accel_1,
            est.theta_2,
            est.omega_2,
            est.accel_2,
            sample,
            requested,
        )

    def _watch_latched(self, now_s: float, status: int) -> None:
        """While latched, report conditions that *start* (e-stop, firmware, comms).

        The motion limits (position, acceleration, gap, current) are not watched:
        with both handles free after a trip they are effects of the trip. What
        is watched is independent of it and must reach the therapist: a link
        lost, a firmware fault, a button pressed.
        """
        source = self._estop_source
        if source is not None:  # every e-stop press is an event
            self._estop_source = None
            self.trip(now_s, FaultCode.ESTOP, f"e-stop ({source})")
        asserted = status & _W_STATUS
        stale = now_s - self._last_fresh_s
        if self._comms and stale > self._comms_limit:
            asserted |= _W_COMMS
        started = asserted & ~self._watched
        self._watched = asserted
        if not started:
            return
        if started & _ESTOP_BIT:
            self.trip(now_s, FaultCode.ESTOP, "e-stop (hardware button)")
        if started & _FIRMWARE_BITS:
            self.trip(now_s, FaultCode.FIRMWARE, _firmware_reason(status), f"status=0x{status:02x}")
        if started & _W_COMMS:
            self.trip(
                now_s,
                FaultCode.COMMS,
                "comms loss: no fresh rig frame",
                f"{stale * 1e3:.2f} ms > {self.limits.comms_timeout_s * 1e3:.2f} ms",
            )

    def check_tick(
        self,
        now_s: float,
        theta_1: float,
        omega_1: float,
        accel_1: float,
        theta_2: float,
        omega_2: float,
        accel_2: float,
        sample: SensorSample,
        requested: Command,
    ) -> Command:
        """Return the command allowed to leave this tick.

        The velocities enter the position limit through the predicted coasting
        stop (``stop_decel_rad_s2``) and the reset's rest condition.
        """
        # Freshness is tracked even while tripped so a reset sees current comms.
        seq = sample.seq
        if seq != self._last_seq:
            self._last_seq = seq
            self._last_fresh_s = now_s
        if self.fault is not None:
            self._watch_latched(now_s, int(sample.status))
            return SAFE_COMMAND
        lim = self.limits
        status = int(sample.status)
        if self._estop_source is not None:
            self.trip(now_s, FaultCode.ESTOP, f"e-stop ({self._estop_source})")
            self._estop_source = None
            return SAFE_COMMAND
        if status & _ESTOP_BIT:
            self.trip(now_s, FaultCode.ESTOP, "e-stop (hardware button)")
            self._watched = status & _W_STATUS
            return SAFE_COMMAND
        if status & _FIRMWARE_BITS:
            if self._clearing and now_s <= self._clear_deadline:
                return CLEAR_FAULT_COMMAND
            self.trip(now_s, FaultCode.FIRMWARE, _firmware_reason(status), f"status=0x{status:02x}")
            self._watched = status & _W_STATUS
            return SAFE_COMMAND
        self._clearing = False
        if self._comms and now_s - self._last_fresh_s > self._comms_limit:
            self.trip(
                now_s,
                FaultCode.COMMS,
                "comms loss: no fresh rig frame",
                f"{(now_s - self._last_fresh_s) * 1e3:.2f} ms > {lim.comms_timeout_s * 1e3:.2f} ms",
            )
            self._watched = _W_COMMS
            return SAFE_COMMAND
        if theta_1 < self._t1_lo or theta_1 > self._t1_hi:
            self.trip(
                now_s,
                FaultCode.POSITION,
                "terminal 1 outside position limits",
                _range_detail("θ1", theta_1, self._t1_lo, self._t1_hi),
            )
            return SAFE_COMMAND
        if theta_2 < self._t2_lo or theta_2 > self._t2_hi:
            self.trip(
                now_s,
                FaultCode.POSITION,
                "terminal 2 outside position limits",
                _range_detail("θ2", theta_2, self._t2_lo, self._t2_hi),
            )
            return SAFE_COMMAND
        k = self._half_inv_decel
        if k > 0.0:
            # Once tripped a terminal coasts on friction alone: trip while its
            # coasting stop still lies within the margin, so no trip (for any
            # reason) can leave the rig's momentum carrying it far past the ROM.
            m = self._stop_margin
            stop_1 = theta_1 + omega_1 * (omega_1 if omega_1 > 0.0 else -omega_1) * k
            stop_2 = theta_2 + omega_2 * (omega_2 if omega_2 > 0.0 else -omega_2) * k
            if stop_1 > self._t1_hi + m or stop_1 < self._t1_lo - m:
                self.trip(
                    now_s,
                    FaultCode.POSITION,
                    "terminal 1 would coast past its position limit",
                    _range_detail("predicted stop θ1", stop_1, self._t1_lo, self._t1_hi),
                )
                return SAFE_COMMAND
            if stop_2 > self._t2_hi + m or stop_2 < self._t2_lo - m:
                self.trip(
                    now_s,
                    FaultCode.POSITION,
                    "terminal 2 would coast past its position limit",
                    _range_detail("predicted stop θ2", stop_2, self._t2_lo, self._t2_hi),
                )
                return SAFE_COMMAND
        current = sample.loop_current_a
        if current > self._current_max or current < -self._current_max:
            self.trip(
                now_s,
                FaultCode.CURRENT,
                "loop current above limit",
                f"|i|={abs(current):.3f} A > {lim.current_max_a:.3f} A",
            )
            return SAFE_COMMAND
        if requested.relay_closed:
            # Coupled-loop limits: with the relay open the handles are free and
            # a brisk free motion or a gap between them is not a hazard.
            amax = self._accel_max
            if accel_1 > amax or accel_1 < -amax or accel_2 > amax or accel_2 < -amax:
                side, acc = (1, accel_1) if abs(accel_1) > amax else (2, accel_2)
                self.trip(
                    now_s,
                    FaultCode.ACCELERATION,
                    f"terminal {side} acceleration above limit",
                    f"{math.degrees(abs(acc)):.0f}°/s² > {math.degrees(amax):.0f}°/s²",
                )
                return SAFE_COMMAND
            gap = theta_1 - theta_2
            if gap > self._gap_max or gap < -self._gap_max:
                self.trip(
                    now_s,
                    FaultCode.GAP,
                    "master–slave position gap above limit",
                    f"|θ1−θ2|={math.degrees(abs(gap)):.2f}° > {math.degrees(lim.gap_max_rad):.1f}°",
                )
                return SAFE_COMMAND
        duty = requested.duty
        if duty > 1.0 or duty < -1.0:
            if duty != duty or duty in (math.inf, -math.inf):
                self.trip(now_s, FaultCode.INVALID_COMMAND, "non-finite duty requested")
                return SAFE_COMMAND
            return Command(
                duty=1.0 if duty > 0.0 else -1.0,
                bridge_enabled=requested.bridge_enabled,
                relay_closed=requested.relay_closed,
                clear_fault=requested.clear_fault,
            )
        if duty != duty:  # NaN compares false with everything
            self.trip(now_s, FaultCode.INVALID_COMMAND, "non-finite duty requested")
            return SAFE_COMMAND
        return requested
