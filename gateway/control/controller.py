"""Master–slave motion-tracking controller ([LI] §3.2.2, Eq. 14–15, Table II).

Each tick, from the two measured terminals (SPEC §2)::

    α   = α_ω + α_θ                                                   (Eq. 14)
    α_ω = Kp_ω·[(ω1 − ω2) + Ki_ω·∫(ω1 − ω2)dt − Kd_ω·dω_f/dt]
    α_θ = Kp_θ·[(θ1 − θ2) + Ki_θ·∫(θ1 − θ2)dt − Kd_θ·dθ_f/dt]
    ω_f, θ_f = (ω2, θ2) if terminal 1 is master, (−ω1, −θ1) if 2 is  (Eq. 15)

sign(α) is the H-bridge direction signal, |α| the PWM duty, e_sup = α·U_s.
With the fixed wiring the error (·1 − ·2) already has the right sign for
either master (Table II); only the derivative input switches.

What a real controller needs and the paper omits (SPEC §2, our choices):

* **Anti-windup**: conditional integration — an integrator does not
  integrate while the output is saturated and its error would push it further
  into saturation; each integral contribution is also capped at the duty limit
  so one loop cannot wind up behind the other.
* **Duty clamp** to [−duty_limit, duty_limit] ⊆ [−1, 1].
* **Derivative low-pass**: the follower's rate signals are differenced and
  low-passed (first order, configurable cutoff) before the Kd terms.
* **Bumpless switching**: when the master (hence the follower) changes, the
  output jump between the old and the new law is held as an offset that
  decays exponentially, so the duty is continuous across the switch.
* **Bumpless engagement**: when the loop closes (first update after
  ``reset``) the gap found between the free handles is taken as a position
  offset that ramps to zero at ``engage_gap_rate_rad_s``; closing a 2° gap at
  once would demand about the 500 °/s² acceleration limit from the rig.
* **Master selection**: at motion onset after both terminals were at rest the
  terminal with the larger |ω| becomes master ([LI] §3.2.2: "initial
  velocities were used to determine the master-slave motion tracking
  direction"). Hysteresis: onset needs |ω| above ``onset_speed_rad_s``; rest
  needs both below the lower ``rest_speed_rad_s`` for ``rest_dwell_s``. The
  master is re-selected at each new onset, so in active-assisted mode it can
  change within a task. ``fixed_master`` pins it (therapist-fixed direction).

Hot path: pure Python floats, no allocation per call.
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from gateway.control.estimator import lowpass_coefficient

__all__ = [
    "ControllerGains",
    "ControllerOptions",
    "MasterSide",
    "MasterSlaveController",
]

MasterSide = Literal[1, 2]


class ControllerGains(BaseModel):
    """Published gains ([LI] §3.2.2, SPEC §2), SI units at the terminal.

    The Ki and Kd factors sit *inside* the Kp bracket (Eq. 14): the integral
    contribution to α is Kp·Ki·∫e, the derivative contribution Kp·Kd·ḟ.
    Units (our reading, SPEC §2): errors in rad and rad/s at the handle.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    kp_omega: float = Field(0.096, ge=0.0, description="velocity Kp, duty per rad/s ([LI] §3.2.2)")
    ki_omega: float = Field(40.0, ge=0.0, description="velocity Ki, 1/s ([LI] §3.2.2)")
    kd_omega: float = Field(0.006, ge=0.0, description="velocity Kd, s ([LI] §3.2.2)")
    kp_theta: float = Field(2.0, ge=0.0, description="position Kp, duty per rad ([LI] §3.2.2)")
    ki_theta: float = Field(50.0, ge=0.0, description="position Ki, 1/s ([LI] §3.2.2)")
    kd_theta: float = Field(0.0048, ge=0.0, description="position Kd, s ([LI] §3.2.2)")


class ControllerOptions(BaseModel):
    """Everything the paper leaves open (all our choices, SPEC §2)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    duty_limit: float = Field(1.0, gt=0.0, le=1.0, description="|α| clamp (PWM duty ≤ 100 %)")
    derivative_cutoff_hz: float = Field(
        100.0, ge=0.0, description="first-order low-pass on the Kd inputs; 0 = unfiltered"
    )
    onset_speed_rad_s: float = Field(
        0.2, gt=0.0, description="|ω| above which motion has started (≈ 11 °/s)"
    )
    rest_speed_rad_s: float = Field(
        0.08, gt=0.0, description="both |ω| below this for rest_dwell_s means rest (≈ 4.6 °/s)"
    )
    rest_dwell_s: float = Field(0.1, ge=0.0, description="time both must stay slow to be at rest")
    bumpless_tau_s: float = Field(
        0.02, ge=0.0, description="decay time of the switch offset; 0 = switch abruptly"
    )
    engage_gap_rate_rad_s: float = Field(
        0.1,
        ge=0.0,
        description=(
            "bumpless engagement: the gap θ1 − θ2 found when the loop closes is taken "
            "as a position offset that ramps to 0 at this rate (≈ 5.7 °/s); 0 = close "
            "the gap at once (a 2° gap then demands ≈ 500 °/s² from the rig)"
        ),
    )
    fixed_master: MasterSide | None = Field(
        None, description="pin the master side (therapist-fixed direction); None = auto"
    )

    @model_validator(mode="after")
    def _hysteresis_ordered(self) -> ControllerOptions:
        if self.rest_speed_rad_s >= self.onset_speed_rad_s:
            raise ValueError(
                "rest_speed_rad_s must be < onset_speed_rad_s "
                f"({self.rest_speed_rad_s} >= {self.onset_speed_rad_s})"
            )
        return self


class MasterSlaveController:
    """Eq. 14–15 with anti-windup, clamp, derivative low-pass and bumpless switching.

    ``update`` returns the duty α ∈ [−duty_limit, duty_limit]. The last
    evaluation's parts are kept as attributes (``alpha``, ``alpha_omega``,
    ``alpha_theta``, ``saturated``) for recording and experiments.
    """

    __slots__ = (
        "_a_d",
        "_bump",
        "_bump_decay",
        "_d_omega_1",
        "_d_omega_2",
        "_d_theta_1",
        "_d_theta_2",
        "_dt",
        "_dwell_ticks",
        "_engage_step",
        "_fixed",
        "_inv_dt",
        "_kd_omega",
        "_kd_theta",
        "_ki_omega",
        "_ki_theta",
        "_kp_omega",
        "_kp_theta",
        "_limit",
        "_offset",
        "_onset",
        "_prev_omega_1",
        "_prev_omega_2",
        "_prev_theta_1",
        "_prev_theta_2",
        "_primed",
        "_rest",
        "_rest_ticks",
        "_side",
        "alpha",
        "alpha_omega",
        "alpha_theta",
        "gains",
        "integral_omega",
        "integral_theta",
        "master",
        "moving",
        "options",
        "saturated",
        "switches",
    )

    def __init__(
        self,
        gains: ControllerGains | None = None,
        dt_s: float = 1e-3,
        options: ControllerOptions | None = None,
    ) -> None:
        if dt_s <= 0.0:
            raise ValueError(f"dt_s must be > 0, got {dt_s}")
        self.gains = gains if gains is not None else ControllerGains()
        self.options = options if options is not None else ControllerOptions()
        g, o = self.gains, self.options
        self._dt = float(dt_s)
        self._inv_dt = 1.0 / self._dt
        self._kp_omega, self._ki_omega, self._kd_omega = g.kp_omega, g.ki_omega, g.kd_omega
        self._kp_theta, self._ki_theta, self._kd_theta = g.kp_theta, g.ki_theta, g.kd_theta
        self._limit = o.duty_limit
        self._a_d = lowpass_coefficient(o.derivative_cutoff_hz, self._dt)
        self._onset = o.onset_speed_rad_s
        self._rest = o.rest_speed_rad_s
        self._dwell_ticks = max(1, round(o.rest_dwell_s * self._inv_dt))
        self._bump_decay = math.exp(-self._dt / o.bumpless_tau_s) if o.bumpless_tau_s > 0 else 0.0
        self._engage_step = o.engage_gap_rate_rad_s * self._dt
        self._fixed: MasterSide | None = o.fixed_master
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Zero integrators, filters and the switch offset; forget the master.

        Called when the loop is opened (safety trip, monitoring only) so no
        stale integral is released when assistance resumes.
        """
        self.integral_omega = 0.0
        self.integral_theta = 0.0
        self._d_omega_1 = self._d_omega_2 = 0.0
        self._d_theta_1 = self._d_theta_2 = 0.0
        self._prev_omega_1 = self._prev_omega_2 = 0.0
        self._prev_theta_1 = self._prev_theta_2 = 0.0
        self._primed = False
        self._offset = 0.0
        self._bump = 0.0
        self._rest_ticks = 0
        self.moving = False
        self.alpha = self.alpha_omega = self.alpha_theta = 0.0
        self.saturated = False
        self.switches = 0
        self.master: MasterSide | None = self._fixed
        # Side whose follower law is in use; before any onset terminal 1 is
        # taken as master (at rest the choice only affects the tiny Kd terms).
        self._side: MasterSide = self._fixed if self._fixed is not None else 1

    def set_fixed_master(self, side: MasterSide | None) -> None:
        """Pin the master (therapist-fixed direction) or return to auto (None).

        Pinning a different side mid-motion switches bumplessly at the next tick.
        """
        if side not in (1, 2, None):
            raise ValueError(f"fixed master must be 1, 2 or None, got {side!r}")
        self._fixed = side
        if side is not None:
            self.master = side

    @property
    def fixed_master(self) -> MasterSide | None:
        return self._fixed

    # ------------------------------------------------------------------ tick
    def update(self, theta_1: float, omega_1: float, theta_2: float, omega_2: float) -> float:
        """One tick of Eq. 14–15; returns α (duty) clamped to the duty limit."""
        dt = self._dt
        if not self._primed:
            self._prev_theta_1, self._prev_theta_2 = theta_1, theta_2
            self._prev_omega_1, self._prev_omega_2 = omega_1, omega_2
            self._primed = True
            if self._engage_step > 0.0:
                self._offset = theta_1 - theta_2

        # Derivative inputs: differenced and low-passed on *both* sides every
        # tick, so that switching the follower never differentiates a jump
        # from (θ2, ω2) to (−θ1, −ω1).
        inv_dt = self._inv_dt
        a = self._a_d
        self._d_omega_1 += a * ((omega_1 - self._prev_omega_1) * inv_dt - self._d_omega_1)
        self._d_omega_2 += a * ((omega_2 - self._prev_omega_2) * inv_dt - self._d_omega_2)
        self._d_theta_1 += a * ((theta_1 - self._prev_theta_1) * inv_dt - self._d_theta_1)
        self._d_theta_2 += a * ((theta_2 - self._prev_theta_2) * inv_dt - self._d_theta_2)
        self._prev_omega_1, self._prev_omega_2 = omega_1, omega_2
        self._prev_theta_1, self._prev_theta_2 = theta_1, theta_2

        # Master selection with hysteresis (onset after rest).
        target: MasterSide = self._side
        s1 = -omega_1 if omega_1 < 0.0 else omega_1
        s2 = -omega_2 if omega_2 < 0.0 else omega_2
        if self.moving:
            if s1 < self._rest and s2 < self._rest:
                self._rest_ticks += 1
                if self._rest_ticks >= self._dwell_ticks:
                    self.moving = False
            else:
                self._rest_ticks = 0
        elif s1 > self._onset or s2 > self._onset:
            self.moving = True
            self._rest_ticks = 0
            if self._fixed is None:
                # Larger initial velocity is master (Eq. 15 condition);
                # an exact tie keeps the current side.
                if s1 > s2:
                    target = 1
                elif s2 > s1:
                    target = 2
                self.master = target
        if self._fixed is not None:
            target = self._fixed

        e_w = omega_1 - omega_2
        off = self._offset
        if off != 0.0:
            # Engagement offset ramps to zero (bumpless engagement).
            step = self._engage_step
            off = off - step if off > step else (off + step if off < -step else 0.0)
            self._offset = off
        e_t = theta_1 - theta_2 - off
        kp_w, ki_w, kd_w = self._kp_omega, self._ki_omega, self._kd_omega
        kp_t, ki_t, kd_t = self._kp_theta, self._ki_theta, self._kd_theta

        if target != self._side:
            # Bumpless transfer: evaluate the old and new laws on the same
            # state and carry the difference as a decaying offset.
            old = self._law(kp_w, ki_w, kd_w, kp_t, ki_t, kd_t, e_w, e_t)
            self._side = target
            new = self._law(kp_w, ki_w, kd_w, kp_t, ki_t, kd_t, e_w, e_t)
            if self._bump_decay > 0.0:
                self._bump += old - new
            self.switches += 1
        else:
            self._bump *= self._bump_decay

        # Tentative integration, then conditional anti-windup.
        i_w = self.integral_omega + e_w * dt
        i_t = self.integral_theta + e_t * dt
        lim = self._limit
        # Cap each integral contribution at the duty limit.
        cap_w = lim / (kp_w * ki_w) if kp_w * ki_w > 0.0 else 0.0
        cap_t = lim / (kp_t * ki_t) if kp_t * ki_t > 0.0 else 0.0
        i_w = cap_w if i_w > cap_w else (-cap_w if i_w < -cap_w else i_w)
        i_t = cap_t if i_t > cap_t else (-cap_t if i_t < -cap_t else i_t)
        if self._side == 1:
            dwf, dtf = self._d_omega_2, self._d_theta_2
        else:
            dwf, dtf = -self._d_omega_1, -self._d_theta_1
        a_w = kp_w * (e_w + ki_w * i_w - kd_w * dwf)
        a_t = kp_t * (e_t + ki_t * i_t - kd_t * dtf)
        raw = a_w + a_t + self._bump
        if raw > lim or raw < -lim:
            # Saturated: freeze any integrator whose error pushes further out.
            out_sign = 1.0 if raw > 0.0 else -1.0
            if e_w * out_sign > 0.0:
                i_w = self.integral_omega
                a_w = kp_w * (e_w + ki_w * i_w - kd_w * dwf)
            if e_t * out_sign > 0.0:
                i_t = self.integral_theta
                a_t = kp_t * (e_t + ki_t * i_t - kd_t * dtf)
            raw = a_w + a_t + self._bump
        self.integral_omega = i_w
        self.integral_theta = i_t
        self.alpha_omega = a_w
        self.alpha_theta = a_t
        if raw > lim:
            out, self.saturated = lim, True
        elif raw < -lim:
            out, self.saturated = -lim, True
        else:
            out, self.saturated = raw, False
        self.alpha = out
        return out

    def _law(
        self,
        kp_w: float,
        ki_w: float,
        kd_w: float,
        kp_t: float,
        ki_t: float,
        kd_t: float,
        e_w: float,
        e_t: float,
    ) -> float:
        """Unclamped Eq. 14 with the current follower and integrals (switch only)."""
        if self._side == 1:
            dwf, dtf = self._d_omega_2, self._d_theta_2
        else:
            dwf, dtf = -self._d_omega_1, -self._d_theta_1
        return kp_w * (e_w + ki_w * self.integral_omega - kd_w * dwf) + kp_t * (
            e_t + ki_t * self.integral_theta - kd_t * dtf
        )
