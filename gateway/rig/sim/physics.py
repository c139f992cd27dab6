"""Physics of the two-motor master–slave loop (SPEC §1.1).

State: loop current i and both terminals (θ1, ω1, θ2, ω2). Equations:

* loop ([LI] Eq. 5, Eq. 29)::

      L_loop·di/dt = kE·N1·ω1 − kE·N2·ω2 + e_bridge − R_loop·i

* terminals ([LI] Eq. 1, 34–35), k = 1, 2::

      J_k·dω_k/dt = τ_limb,k + τ_motor,k − b_k·ω_k − τ_coulomb,k(ω_k) − τ_grav,k(θ_k)
      τ_motor,1 = −η1^s1·N1·kM·i,   τ_motor,2 = +η2^s2·N2·kM·i

  Positive i brakes terminal 1 and drives terminal 2 (terminal 1 master moving
  forward). The exponent s_k ∈ [−1, 1] is the smoothed sign of the power flowing
  from motor k into its handle: s = +1 → η (motor drives the handle, torque
  reaching the handle is η·N·T_M), s = −1 → 1/η (the handle back-drives the motor
  and must supply N·T_M/η) — [LI] Eq. 1. We use s = sign(T_M)·tanh(ω/ω_η): it is
  zero whenever the power is zero, and it is smooth in ω, the only variable it
  switches on while torque is non-zero, so the held value cannot chatter.
  η^s ≤ 1 when the motor drives and ≥ 1 when it is back-driven, so the gear
  always dissipates (η^s − 1)·... never generates energy.

Integration. The electrical pole (L_loop/R_loop ≈ 0.2 ms) is far faster than
the 1 ms tick, so explicit schemes at 1 ms blow up. The linear core (inductance,
resistance, back-EMF/torque coupling, inertia, viscous friction, θ = ∫ω and the
charge ∫i) is advanced by its exact zero-order-hold transition matrices
(matrix exponential, computed once per sub-step length and cached). The
nonlinear terms — Coulomb friction, gravity, the gear-efficiency correction,
the limb torque — are held over each sub-step, evaluated where they matter
most for accuracy: the gear correction with the mid-sub-step current predicted
by the ideal-gear core (clipped to the bridge limit), Coulomb friction and the
efficiency blend at the mid-sub-step velocity extrapolated from the previous
increment, gravity at the predicted mid-sub-step angle. ``RigParams.substeps``
(default 2 per 1 ms tick) only refreshes these held terms; the stiff electrical
pole is exact at any step. Each step costs a few dozen float operations on
plain Python floats (no numpy per call, no allocation): ≈ 4 µs at 2 sub-steps.

Relay and bridge (our modelling of the hardware states):

* relay open: the motors are disconnected from each other, the loop is open,
  i = 0 at once (the inductive energy ½·L·i² goes to the relay snubber and is
  booked as dissipated); the handles are free apart from friction and inertia.
* relay closed, bridge enabled: e_bridge = α·U_s (α ∈ [−1, 1]) while the H-bridge
  keeps |i| ≤ I_max (3 A) by lowering its own voltage (cycle-by-cycle current
  limiting, never beyond ±U_s). If the motors alone drive more than I_max even
  against −U_s the current exceeds the limit and the supervisor must trip.
* relay closed, bridge disabled: all four switches are off, so the loop can only
  conduct through two body diodes into the supply. The loop is effectively open
  until |kE·(N1·ω1 − N2·ω2)| exceeds U_s + 2·V_f (≈ 10 rad/s of velocity
  difference at 66:1); then current flows back into the supply against
  U_s + 2·V_f and stops (diode blocks) at its zero crossing. A disabled bridge is
  therefore NOT the "motors directly connected, no e_sup" condition of [LI]
  §3.3.4A: that one is bridge enabled with α = 0 (the bridge's low-side switches
  close the loop, e_bridge = 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.linalg import expm

from gateway.rig.sim.params import RigParams

__all__ = ["EnergyLedger", "PhysicsState", "RigPhysics", "StepInfo"]


class PhysicsState(NamedTuple):
    """Loop current (A) and terminal angles (rad) / rates (rad/s), own frames.

    A NamedTuple, not a frozen dataclass: one is built per tick for the limb
    source, and a frozen dataclass costs ≈ 3× as much to construct.
    """

    i_a: float = 0.0
    theta_1_rad: float = 0.0
    omega_1_rad_s: float = 0.0
    theta_2_rad: float = 0.0
    omega_2_rad_s: float = 0.0


@dataclass(slots=True)
class EnergyLedger:
    """Cumulative energy terms (J) since the last ``reset``; filled when tracking.

    Sources: work done on the system by the bridge/supply, the limbs and gravity.
    Sinks: resistive (R_loop·i²), viscous (b·ω²), Coulomb, gearhead and relay
    (inductive energy dumped when the loop opens or a diode blocks).
    Balance: sources − sinks = Δ(½·L·i² + ½·J1·ω1² + ½·J2·ω2²).
    """

    supply_j: float = 0.0
    limb_1_j: float = 0.0
    limb_2_j: float = 0.0
    gravity_j: float = 0.0
    resistive_j: float = 0.0
    viscous_j: float = 0.0
    coulomb_j: float = 0.0
    gear_j: float = 0.0
    relay_j: float = 0.0

    @property
    def sources_j(self) -> float:
        return self.supply_j + self.limb_1_j + self.limb_2_j + self.gravity_j

    @property
    def dissipated_j(self) -> float:
        return self.resistive_j + self.viscous_j + self.coulomb_j + self.gear_j + self.relay_j

    def reset(self) -> None:
        for name in self.__slots__:
            setattr(self, name, 0.0)


@dataclass(slots=True)
class StepInfo:
    """What happened during the last ``step`` (one reused object, no allocation).

    Means are over the step; torques are handle-side at the end of the step.
    """

    e_bridge_mean_v: float = 0.0  # voltage the bridge actually applied (after limiting)
    i_mean_a: float = 0.0
    p_sup_mean_w: float = 0.0  # e_bridge·i, [LI] Eq. 17
    current_limited: bool = False
    motor_torque_1_nm: float = 0.0  # τ_motor,k: torque the motor/gear unit puts on the handle
    motor_torque_2_nm: float = 0.0
    accel_1_rad_s2: float = 0.0  # Δω/Δt over the step
    accel_2_rad_s2: float = 0.0
    conducting: bool = False


def _zoh(a: np.ndarray, b: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretisation: x' = Φx + Γu with Φ = e^{Ah}, Γ = ∫e^{As}ds·B (Van Loan)."""
    n, m = a.shape[0], b.shape[1]
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = a
    aug[:n, n:] = b
    e = expm(aug * h)
    return e[:n, :n], e[:n, n:]


@dataclass(frozen=True, slots=True)
class _Matrices:
    """ZOH coefficients for one sub-step length, as plain float tuples."""

    # closed loop: rows (i, ω1, ω2, Δθ1, Δθ2, ∫i) × (i, ω1, ω2 | e, τ1, τ2) → 36 floats
    closed: tuple[float, ...]
    # open loop, per side: (a, g, c, d): ω' = a·ω + g·τ, Δθ = c·ω + d·τ
    open_1: tuple[float, float, float, float]
    open_2: tuple[float, float, float, float]


class RigPhysics:
    """Integrator of the loop + terminals; one ``step`` per control tick.

    ``track_energy=True`` fills :attr:`energy` (costs a mid-step evaluation per
    sub-step for Simpson quadrature of the quadratic losses); leave it off in the
    real-time loop.
    """

    def __init__(self, params: RigParams | None = None, *, track_energy: bool = False) -> None:
        self.params = params if params is not None else RigParams()
        self.track_energy = track_energy
        self.energy = EnergyLedger()
        self.info = StepInfo()
        self.t_s = 0.0
        self._cache: dict[float, tuple[_Matrices, _Matrices]] = {}
        p = self.params
        self._k = p.torque_constant_nm_per_a
        self._n1 = p.gear_ratio_1
        self._n2 = p.gear_ratio_2
        self._ln_eta1 = math.log(p.gear_efficiency_1)
        self._ln_eta2 = math.log(p.gear_efficiency_2)
        self._inv_wb = 1.0 / p.efficiency_blend_rad_s
        self._wg = p.friction_guard_rad_s
        self._fc1 = p.gear_ratio_1 * p.no_load_torque_nm  # reflected N·T0
        self._fc2 = p.gear_ratio_2 * p.no_load_torque_nm
        self._mgr1 = p.gravity_torque_amplitude_nm(1)
        self._mgr2 = p.gravity_torque_amplitude_nm(2)
        self._th = p.horizontal_angle_rad
        self._j1 = p.terminal_inertia_kg_m2(1)
        self._j2 = p.terminal_inertia_kg_m2(2)
        self._b1 = p.terminal_viscous_nm_s_rad(1)
        self._b2 = p.terminal_viscous_nm_s_rad(2)
        self._r = p.loop_resistance_ohm
        self._l = p.loop_inductance_h
        self._us = p.supply_voltage_v
        self._imax = p.current_limit_a
        self._vclamp = p.supply_voltage_v + 2.0 * p.diode_drop_v
        self._n_sub = p.substeps
        self.i = 0.0
        self.theta_1 = 0.0
        self.omega_1 = 0.0
        self.theta_2 = 0.0
        self.omega_2 = 0.0
        self._dw1 = 0.0
        self._dw2 = 0.0
        self._last_n = self._n_sub

    # ------------------------------------------------------------------ state
    @property
    def state(self) -> PhysicsState:
        return PhysicsState(self.i, self.theta_1, self.omega_1, self.theta_2, self.omega_2)

    def set_state(self, state: PhysicsState) -> None:
        self.i = float(state.i_a)
        self.theta_1 = float(state.theta_1_rad)
        self.omega_1 = float(state.omega_1_rad_s)
        self.theta_2 = float(state.theta_2_rad)
        self.omega_2 = float(state.omega_2_rad_s)
        self._dw1 = self._dw2 = 0.0

    def stored_energy_j(self) -> float:
        """Magnetic + kinetic energy ½·L·i² + ½·J1·ω1² + ½·J2·ω2² (J)."""
        return 0.5 * (
            self._l * self.i * self.i
            + self._j1 * self.omega_1 * self.omega_1
            + self._j2 * self.omega_2 * self.omega_2
        )

    def gravity_torque_nm(self, side: int, theta_rad: float) -> float:
        """τ_grav,k(θ) = m·g·r·cos(θ − θ_h), pulling towards negative θ."""
        mgr = self._mgr1 if side == 1 else self._mgr2
        return mgr * math.cos(theta_rad - self._th)

    # -------------------------------------------------------------- matrices
    def _matrices(self, h: float) -> tuple[_Matrices, _Matrices]:
        """(full sub-step, half sub-step) coefficients, computed once per h."""
        got = self._cache.get(h)
        if got is None:
            if len(self._cache) >= 16:
                self._cache.clear()  # a caller varying dt must not grow this without bound
            got = (self._build(h), self._build(0.5 * h))
            self._cache[h] = got
        return got

    def _build(self, h: float) -> _Matrices:
        k, n1, n2 = self._k, self._n1, self._n2
        j1, j2, b1, b2, r, l_ = self._j1, self._j2, self._b1, self._b2, self._r, self._l
        # states: i, ω1, ω2, θ1, θ2, q=∫i dt ; inputs: e, τ1, τ2
        a = np.zeros((6, 6))
        a[0, 0] = -r / l_
        a[0, 1] = k * n1 / l_
        a[0, 2] = -k * n2 / l_
        a[1, 0] = -n1 * k / j1
        a[1, 1] = -b1 / j1
        a[2, 0] = n2 * k / j2
        a[2, 2] = -b2 / j2
        a[3, 1] = 1.0
        a[4, 2] = 1.0
        a[5, 0] = 1.0
        b = np.zeros((6, 3))
        b[0, 0] = 1.0 / l_
        b[1, 1] = 1.0 / j1
        b[2, 2] = 1.0 / j2
        phi, gam = _zoh(a, b, h)
        closed = tuple(float(v) for row in range(6) for v in (*phi[row, :3], *gam[row, :]))

        def open_side(j: float, bb: float) -> tuple[float, float, float, float]:
            ao = np.array([[-bb / j, 0.0], [1.0, 0.0]])
            bo = np.array([[1.0 / j], [0.0]])
            p, g = _zoh(ao, bo, h)
            return float(p[0, 0]), float(g[0, 0]), float(p[1, 0]), float(g[1, 0])

        return _Matrices(closed, open_side(j1, b1), open_side(j2, b2))

    # ------------------------------------------------------------------ step
    def step(
        self,
        dt_s: float,
        e_sup_v: float,
        relay_closed: bool,
        bridge_enabled: bool,
        tau_limb_1_nm: float,
        tau_limb_2_nm: float,
    ) -> None:
        """Advance by ``dt_s`` with the bridge voltage and limb torques held (ZOH).

        ``e_sup_v`` is the bridge voltage requested (α·U_s, clipped to ±U_s); it
        only acts with the relay closed and the bridge enabled.
        """
        n = self._n_sub
        h = dt_s / n
        full, half = self._matrices(h)
        (
            p00, p01, p02, g00, g01, g02,
            p10, p11, p12, g10, g11, g12,
            p20, p21, p22, g20, g21, g22,
            p30, p31, p32, g30, g31, g32,
            p40, p41, p42, g40, g41, g42,
            p50, p51, p52, g50, g51, g52,
        ) = full.closed  # fmt: skip
        oa1, og1, oc1, od1 = full.open_1
        oa2, og2, oc2, od2 = full.open_2
        us = self._us
        e_cmd = us if e_sup_v > us else (-us if e_sup_v < -us else e_sup_v)
        k, n1, n2 = self._k, self._n1, self._n2
        kn1, kn2 = k * n1, k * n2
        wg, fc1, fc2 = self._wg, self._fc1, self._fc2
        mgr1, mgr2, th = self._mgr1, self._mgr2, self._th
        ln1, ln2, inv_wb = self._ln_eta1, self._ln_eta2, self._inv_wb
        imax, vclamp = self._imax, self._vclamp
        track = self.track_energy
        ledger = self.energy
        cos, tanh, exp = math.cos, math.tanh, math.exp
        i, t1, w1, t2, w2 = self.i, self.theta_1, self.omega_1, self.theta_2, self.omega_2
        w1_start, w2_start = w1, w2
        # last velocity increment per sub-step (carried across ticks and sub-step sizes)
        dw1 = self._dw1 * (1.0 / n) * self._last_n
        dw2 = self._dw2 * (1.0 / n) * self._last_n
        q_sum = 0.0
        eq_sum = 0.0
        e_sum = 0.0
        limited = False
        conducting = False
        c1 = c2 = 0.0
        hh = 0.5 * h
        for _ in range(n):
            # --- held nonlinear terms --------------------------------------
            # guarded Coulomb friction ([KIM] Fig. 5(a)): linear inside |ω| < ω_guard
            # evaluated at the mid-sub-step velocity extrapolated from the last
            # increment (second order; the first sub-step of a tick reuses it too)
            m1 = w1 + 0.5 * dw1
            m2 = w2 + 0.5 * dw2
            f1 = fc1 * (m1 / wg if -wg < m1 < wg else (1.0 if m1 > 0.0 else -1.0))
            f2 = fc2 * (m2 / wg if -wg < m2 < wg else (1.0 if m2 > 0.0 else -1.0))
            gr1 = mgr1 * cos(t1 + hh * w1 - th) if mgr1 else 0.0
            gr2 = mgr2 * cos(t2 + hh * w2 - th) if mgr2 else 0.0
            u1 = tau_limb_1_nm - f1 - gr1
            u2 = tau_limb_2_nm - f2 - gr2
            if relay_closed and (bridge_enabled or i != 0.0 or abs(kn1 * w1 - kn2 * w2) > vclamp):
                conducting = True
                if bridge_enabled:
                    e = e_cmd
                else:
                    # diode clamp: the bridge opposes the current with U_s + 2·V_f
                    d = i if i != 0.0 else kn1 * w1 - kn2 * w2
                    e = -vclamp if d > 0.0 else vclamp
                # gear-efficiency correction, held, at the predicted mid-step current
                ip = p00 * i + p01 * w1 + p02 * w2 + g00 * e + g01 * u1 + g02 * u2
                if bridge_enabled:
                    # the bridge will hold |i| ≤ I_max; predict with the limited current
                    ip = imax if ip > imax else (-imax if ip < -imax else ip)
                im = 0.5 * (i + ip)
                tm1 = -kn1 * im  # ideal handle-side motor torques
                tm2 = kn2 * im
                s1 = tanh(m1 * inv_wb)
                s2 = tanh(m2 * inv_wb)
                if tm1 < 0.0:
                    s1 = -s1
                if tm2 < 0.0:
                    s2 = -s2
                c1 = (exp(s1 * ln1) - 1.0) * tm1
                c2 = (exp(s2 * ln2) - 1.0) * tm2
                v1 = u1 + c1
                v2 = u2 + c2
                i_n = p00 * i + p01 * w1 + p02 * w2 + g00 * e + g01 * v1 + g02 * v2
                if bridge_enabled and (i_n > imax or i_n < -imax):
                    # H-bridge current limit: lower the bridge voltage (within ±U_s)
                    target = imax if i_n > 0.0 else -imax
                    e_new = e + (target - i_n) / g00
                    if -us <= e_new <= us:
                        i_n = target  # exactly: a rounding hair above 3 A must not trip safety
                    else:
                        e_new = us if e_new > us else -us  # the bridge cannot hold the limit
                        i_n += g00 * (e_new - e)
                    e = e_new
                    limited = True
                w1_n = p10 * i + p11 * w1 + p12 * w2 + g10 * e + g11 * v1 + g12 * v2
                w2_n = p20 * i + p21 * w1 + p22 * w2 + g20 * e + g21 * v1 + g22 * v2
                d1 = p30 * i + p31 * w1 + p32 * w2 + g30 * e + g31 * v1 + g32 * v2
                d2 = p40 * i + p41 * w1 + p42 * w2 + g40 * e + g41 * v1 + g42 * v2
                q = p50 * i + p51 * w1 + p52 * w2 + g50 * e + g51 * v1 + g52 * v2
                if track:
                    self._track_closed(half, i, w1, w2, e, v1, v2, i_n, w1_n, w2_n, h)
                    ledger.supply_j += e * q
                    ledger.limb_1_j += tau_limb_1_nm * d1
                    ledger.limb_2_j += tau_limb_2_nm * d2
                    ledger.gravity_j -= gr1 * d1 + gr2 * d2
                    ledger.coulomb_j += f1 * d1 + f2 * d2
                    ledger.gear_j -= c1 * d1 + c2 * d2
                if not bridge_enabled and i_n * e > 0.0:
                    # the diode blocks at the current's zero crossing
                    if track:
                        ledger.relay_j += 0.5 * self._l * i_n * i_n
                    i_n = 0.0
                q_sum += q
                eq_sum += e * q
                e_sum += e
                dw1 = w1_n - w1
                dw2 = w2_n - w2
                i, w1, w2 = i_n, w1_n, w2_n
                t1 += d1
                t2 += d2
            else:
                if i != 0.0:
                    # relay opened (or diode blocked): the loop current stops at once
                    if track:
                        ledger.relay_j += 0.5 * self._l * i * i
                    i = 0.0
                c1 = c2 = 0.0
                w1_n = oa1 * w1 + og1 * u1
                w2_n = oa2 * w2 + og2 * u2
                d1 = oc1 * w1 + od1 * u1
                d2 = oc2 * w2 + od2 * u2
                if track:
                    self._track_open(half, w1, w2, u1, u2, w1_n, w2_n, h)
                    ledger.limb_1_j += tau_limb_1_nm * d1
                    ledger.limb_2_j += tau_limb_2_nm * d2
                    ledger.gravity_j -= gr1 * d1 + gr2 * d2
                    ledger.coulomb_j += f1 * d1 + f2 * d2
                dw1 = w1_n - w1
                dw2 = w2_n - w2
                w1, w2 = w1_n, w2_n
                t1 += d1
                t2 += d2
        self.i, self.theta_1, self.omega_1, self.theta_2, self.omega_2 = i, t1, w1, t2, w2
        self._dw1, self._dw2, self._last_n = dw1, dw2, n
        self.t_s += dt_s
        info = self.info
        info.e_bridge_mean_v = e_sum / n if bridge_enabled or conducting else 0.0
        info.i_mean_a = q_sum / dt_s
        info.p_sup_mean_w = eq_sum / dt_s
        info.current_limited = limited
        info.conducting = conducting
        # end-of-step handle-side motor torques (for sensors and experiments)
        tm1 = -kn1 * i
        tm2 = kn2 * i
        s1 = tanh(w1 * inv_wb)
        s2 = tanh(w2 * inv_wb)
        if tm1 < 0.0:
            s1 = -s1
        if tm2 < 0.0:
            s2 = -s2
        info.motor_torque_1_nm = exp(s1 * ln1) * tm1
        info.motor_torque_2_nm = exp(s2 * ln2) * tm2
        info.accel_1_rad_s2 = (w1 - w1_start) / dt_s
        info.accel_2_rad_s2 = (w2 - w2_start) / dt_s

    # ------------------------------------------------------- energy tracking
    def _track_closed(
        self,
        half: _Matrices,
        i: float,
        w1: float,
        w2: float,
        e: float,
        v1: float,
        v2: float,
        i_n: float,
        w1_n: float,
        w2_n: float,
        h: float,
    ) -> None:
        """Simpson quadrature of R·i² and b·ω² with the exact mid-step state."""
        m = half.closed
        mid = [
            m[r * 6] * i + m[r * 6 + 1] * w1 + m[r * 6 + 2] * w2
            + m[r * 6 + 3] * e + m[r * 6 + 4] * v1 + m[r * 6 + 5] * v2
            for r in range(3)
        ]  # fmt: skip
        self._book_losses(i, w1, w2, mid[0], mid[1], mid[2], i_n, w1_n, w2_n, h)

    def _track_open(
        self,
        half: _Matrices,
        w1: float,
        w2: float,
        u1: float,
        u2: float,
        w1_n: float,
        w2_n: float,
        h: float,
    ) -> None:
        a1, g1, _, _ = half.open_1
        a2, g2, _, _ = half.open_2
        w1m = a1 * w1 + g1 * u1
        w2m = a2 * w2 + g2 * u2
        self._book_losses(0.0, w1, w2, 0.0, w1m, w2m, 0.0, w1_n, w2_n, h)

    def _book_losses(
        self,
        i0: float,
        w10: float,
        w20: float,
        im: float,
        w1m: float,
        w2m: float,
        i1: float,
        w11: float,
        w21: float,
        h: float,
    ) -> None:
        r, b1, b2 = self._r, self._b1, self._b2
        self.energy.resistive_j += h / 6.0 * r * (i0 * i0 + 4.0 * im * im + i1 * i1)
        self.energy.viscous_j += (
            h
            / 6.0
            * (
                b1 * (w10 * w10 + 4.0 * w1m * w1m + w11 * w11)
                + b2 * (w20 * w20 + 4.0 * w2m * w2m + w21 * w21)
            )
        )
