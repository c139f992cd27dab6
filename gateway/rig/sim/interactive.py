"""Interactive limb source: a person in the browser drives the active limb (SPEC §9).

The browser sends either a *position target* (mouse or gamepad axis mapped to
an angle) or a *velocity* (keys held: up/down at a fixed speed). The asyncio
side calls :meth:`InteractiveLimb.set_input`; the real-time thread calls
:meth:`InteractiveLimb.torques` every tick. The active limb (the one named by
the control direction; terminal 1 = left handle, terminal 2 = right handle)
pulls its handle towards the target through an arm-like impedance; the other
limb follows the training mode exactly as the virtual subject's does
(:class:`gateway.rig.sim.subject.LimbPair`): limp in passive-driven, helping in
active-assisted, resisting in active-resisted, absent in unilateral.

Thread safety without blocking the tick: every input is published as one
immutable tuple by a single attribute assignment (atomic under the GIL); the
real-time thread only reads that attribute and never takes the writers' lock.
In the deployed gateway the browser's input arrives instead through a
shared-memory slot (:mod:`gateway.stream.limbslot`) that the websocket process
writes and :meth:`torques` reads once per tick; the newer of the two wins.
Target angles are rate-limited so a mouse jump cannot demand an acceleration
that trips the safety supervisor; a velocity input that is not refreshed within
``velocity_timeout_s`` of simulated time decays to zero (a lost key-up must not
drive the handle to its limit).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable

from pydantic import BaseModel, ConfigDict, Field, model_validator

from gateway.stream.limbslot import LimbSlot

from .subject import HandleState, LimbPair, SubjectConfig

__all__ = ["InteractiveConfig", "InteractiveLimb"]


class InteractiveConfig(BaseModel):
    """How browser input becomes limb torque (our choices)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    stiffness_nm_rad: float = Field(
        30.0, gt=0, description="Stiffness pulling the handles towards the target."
    )
    damping_nm_s_rad: float = Field(2.0, ge=0, description="Damping about the target velocity.")
    friction_ff_nm: float = Field(
        0.8,
        ge=0,
        description="Feedforward against the rig's friction in the target's direction of motion.",
    )
    friction_omega_scale_rad_s: float = Field(0.03, gt=0)
    max_target_speed_rad_s: float = Field(
        math.radians(60.0), gt=0, description="Rate limit of the target (≤ 60 °/s)."
    )
    max_target_accel_rad_s2: float = Field(
        math.radians(200.0),
        gt=0,
        description="Acceleration limit of the target, well under the 500 °/s² safety trip.",
    )
    min_angle_rad: float = Field(math.radians(-5.0), description="Lower bound of the target.")
    max_angle_rad: float = Field(math.radians(100.0), description="Upper bound of the target.")
    position_time_constant_s: float = Field(
        0.15, gt=0, description="Time constant with which the target follows a pointer."
    )
    velocity_timeout_s: float = Field(
        0.3, gt=0, description="A velocity input older than this (simulated time) is zero."
    )

    @model_validator(mode="after")
    def _check(self) -> InteractiveConfig:
        if not self.min_angle_rad < self.max_angle_rad:
            raise ValueError("min_angle_rad must be below max_angle_rad")
        return self


# Published input: (sequence, kind, value); kind 0 = none, 1 = position, 2 = velocity.
_Input = tuple[int, int, float]


class InteractiveLimb(LimbPair):
    """``LimbTorqueSource`` whose active limb follows browser input."""

    def __init__(
        self,
        config: InteractiveConfig | None = None,
        limbs: SubjectConfig | None = None,
        *,
        dt_s: float = 1e-3,
        gravity_torque: Callable[[int, float], float] | None = None,
        mode: object = "active-assisted",
        direction: object = "left-to-right",
        pattern: object = "bimanual",
    ) -> None:
        """``limbs`` gives the body (caps, impairment, force sharing) of both limbs."""
        super().__init__(limbs, dt_s=dt_s, gravity_torque=gravity_torque)
        self.input_config = config or InteractiveConfig()
        self._lock = threading.Lock()  # serialises writers only
        self._seq = 0
        self._input: _Input = (0, 0, 0.0)
        self._positioning = False  # the person drives in the mode's roles at all times
        self._set_roles(mode, direction, pattern)
        self._pending_roles: tuple[object, object, object] | None = None  # from set_mode
        self._pending_positioning: bool | None = None
        self._pending_rebase = False
        self._rebase_drive: float | None = None
        # Real-time state (touched by the tick thread only).
        self._target: float | None = None
        self._target_w = 0.0
        self._seen_seq = 0
        self._seen_t = 0.0
        self._cur: tuple[int, float] = (0, 0.0)  # the input in force (kind, value)
        self._last_t: float | None = None
        # Inputs the websocket process writes to shared memory (deployed mode:
        # gateway.stream.limbslot); None: only set_input.
        self._slot: LimbSlot | None = None
        self._slot_floor = 0  # slot inputs up to this count predate the last rebase
        self._slot_seen = 0

    # --- asyncio side -------------------------------------------------------------
    def set_input(
        self, *, position_rad: float | None = None, velocity_rad_s: float | None = None
    ) -> None:
        """Publish the browser's input: a target angle *or* a target velocity.

        Safe to call from any thread; never blocks the real-time thread.
        ``set_input()`` with neither argument releases the input (hold still).
        """
        if position_rad is not None and velocity_rad_s is not None:
            raise ValueError("give a position or a velocity, not both")
        if position_rad is not None:
            kind, value = 1, float(position_rad)
        elif velocity_rad_s is not None:
            kind, value = 2, float(velocity_rad_s)
        else:
            kind, value = 0, 0.0
        if not math.isfinite(value):
            raise ValueError("input must be finite")
        with self._lock:
            self._seq += 1
            self._input = (self._seq, kind, value)

    def attach_slot(self, slot: LimbSlot) -> None:
        """Also read input from ``slot`` every tick (what is in it now is old)."""
        self._slot_floor = slot.read_count()
        self._slot = slot

    def set_mode(self, mode: object, direction: object, pattern: object) -> None:
        """Change mode/direction/pattern (validated now, applied at the next tick)."""
        probe = LimbPair(self.config)
        probe._set_roles(mode, direction, pattern)  # raises on bad values
        with self._lock:
            self._pending_roles = (mode, direction, pattern)

    def rebase(self, drive_nm: float | None = None) -> None:
        """Start again from where the handles are and how fast they move (bumpless
        take-over from another source), from that source's central drive
        ``drive_nm`` (None: not known). An input left from an earlier turn is
        dropped here, not at the tick, so input sent right after still counts."""
        if drive_nm is not None and not math.isfinite(drive_nm):
            raise ValueError("drive_nm must be finite")
        with self._lock:
            self._seq += 1
            self._input = (self._seq, 0, 0.0)
            if self._slot is not None:
                self._slot_floor = self._slot.read_count()
        self._rebase_drive = drive_nm
        self._pending_rebase = True

    def handover_state(self) -> tuple[float | None, float | None, float | None]:
        """(target θ rad, target ω rad/s, central drive N·m) to hand the limb on
        with; all None when not known (no tick since the take-over)."""
        target = self._target
        if target is None or self._pending_rebase:
            return None, None, None
        return target, self._target_w, self.breakdown.drive_nm

    def set_positioning(self, on: bool) -> None:
        """Between tasks (loop open): both handles follow the input together, as when a
        therapist places the limp or free handle (see ``VirtualSubject``)."""
        self._pending_positioning = bool(on)

    # --- real-time side ----------------------------------------------------------
    def torques(self, t_s: float, state: HandleState) -> tuple[float, float]:
        """Handle-side limb torques (τ_limb,1, τ_limb,2) in N·m for this tick."""
        roles = self._pending_roles
        if roles is not None:
            self._pending_roles = None
            self._set_roles(*roles)
        positioning = self._pending_positioning
        if positioning is not None:
            self._pending_positioning = None
            self._set_positioning(positioning)
        rebase = self._pending_rebase
        if rebase:
            self._target = None
            self._last_t = None  # the time since our last turn is not one tick
        cfg = self.input_config
        th1 = state.theta_1_rad
        w1 = state.omega_1_rad_s
        th2 = state.theta_2_rad
        w2 = state.omega_2_rad_s
        seen, seen_w = self._seen(th1, w1, th2, w2)
        dt = self.dt_s if self._last_t is None else max(t_s - self._last_t, 0.0)
        self._last_t = t_s
        if self._target is None:
            # From the handles' state: a target at rest under a moving limb
            # would stop it with a torque step.
            self._target = seen
            self._target_w = seen_w
            self._rest = seen

        seq, kind, value = self._input
        if seq != self._seen_seq:
            self._seen_seq = seq
            self._seen_t = t_s
            self._cur = (kind, value)
        slot = self._slot
        if slot is not None:
            got = slot.read()  # never blocks; None: mid-write, read again next tick
            if got is not None:
                n = got[0]
                if n != self._slot_seen and n > self._slot_floor:
                    self._slot_seen = n
                    self._seen_t = t_s
                    self._cur = (got[1], got[2])
        kind, value = self._cur
        # Desired target velocity from the input, then rate/acceleration limits.
        if kind == 1:
            # First-order approach to the pointer, then the same limits as keys.
            want_w = (value - self._target) / cfg.position_time_constant_s
        elif kind == 2 and t_s - self._seen_t <= cfg.velocity_timeout_s:
            want_w = value
        else:
            want_w = 0.0
        vmax = cfg.max_target_speed_rad_s
        want_w = vmax if want_w > vmax else (-vmax if want_w < -vmax else want_w)
        # Brake ahead of the angle bounds at the acceleration limit: a target
        # stopped dead at a bound flung the handles past the safety limit.
        two_a = 2.0 * cfg.max_target_accel_rad_s2
        if want_w > 0.0:
            room = cfg.max_angle_rad - self._target
            reach = math.sqrt(two_a * room) if room > 0.0 else 0.0
            want_w = reach if want_w > reach else want_w
        elif want_w < 0.0:
            room = self._target - cfg.min_angle_rad
            reach = math.sqrt(two_a * room) if room > 0.0 else 0.0
            want_w = -reach if want_w < -reach else want_w
        dv = cfg.max_target_accel_rad_s2 * dt
        w = self._target_w
        w = w + dv if want_w > w + dv else (w - dv if want_w < w - dv else want_w)
        target = self._target + w * dt
        if target > cfg.max_angle_rad:
            target, w = cfg.max_angle_rad, 0.0
        elif target < cfg.min_angle_rad:
            target, w = cfg.min_angle_rad, 0.0
        # The target's acceleration, fed forward through the limbs' internal model
        # of the moved inertia (as the virtual subject does): without it the
        # impedance lags and overshoots, and a key released after a held key
        # gave ~550 °/s² at the handles for a 200 °/s² target (issue 12).
        # Bounded: a target stopped at its angle bound is not an acceleration.
        accel = (w - self._target_w) / dt if dt > 0.0 else 0.0
        amax = cfg.max_target_accel_rad_s2
        accel = amax if accel > amax else (-amax if accel < -amax else accel)
        self._target, self._target_w = target, w

        drive = (
            cfg.stiffness_nm_rad * (target - seen)
            + cfg.damping_nm_s_rad * (w - seen_w)
            + cfg.friction_ff_nm * math.tanh(w / cfg.friction_omega_scale_rad_s)
            + self.config.ff_inertia_kg_m2 * accel
        )
        if rebase:
            self._pending_rebase = False
            self._take_drive(self._rebase_drive, drive)
        if self._drive_off != 0.0:
            drive = self._carry_drive(drive)
        self.breakdown.theta_c_rad = target
        # The person supplies their own variability: no synthetic motor noise.
        return self._distribute(drive, w, th1, w1, th2, w2, 0.0, 0.0)

    @property
    def target_rad(self) -> float | None:
        """Current (rate-limited) target angle; None before the first tick."""
        return self._target
