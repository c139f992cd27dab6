"""The built-in simulated rig: :class:`RigPhysics` behind the :class:`Rig` lifecycle.

``read()`` reports what a real rig's firmware would (SPEC §1.1, DESIGN §3):
motor-side encoder counts quantised to 2048 counts per motor revolution, the
loop current, the status word and, when fitted, the two handle-base torque
transducers with seeded noise. ``write(cmd)`` applies relay / bridge / duty and
then advances the physics by one tick ``dt_s`` with the limb torques the
``limb_source`` returns at the start of the tick (held over the tick, ZOH).

The simulator is self-clocked: it has no link to lose and no firmware
watchdog (SPEC §3); ``clear_fault`` is accepted and ignored.
"""

from __future__ import annotations

import math
import random
from typing import Protocol, runtime_checkable

from gateway.rig.base import (
    COUNTS_PER_MOTOR_REV,
    SAFE_COMMAND,
    Command,
    Rig,
    SensorSample,
    StatusBits,
)
from gateway.rig.sim.params import RigParams
from gateway.rig.sim.physics import PhysicsState, RigPhysics

__all__ = ["LimbTorqueSource", "SimRig"]


@runtime_checkable
class LimbTorqueSource(Protocol):
    """Anything that pushes on the handles: a virtual subject, a browser user, a bench motor."""

    def torques(self, t_s: float, state: PhysicsState) -> tuple[float, float]:
        """Handle-side torques (N·m) applied by limb 1 and limb 2 at time ``t_s``."""
        ...


def _status_word(relay: bool, bridge: bool, limited: bool, torques: bool) -> StatusBits:
    status = StatusBits.NONE
    if relay:
        status |= StatusBits.RELAY_CLOSED
    if bridge:
        status |= StatusBits.BRIDGE_ENABLED
    if limited:
        status |= StatusBits.CURRENT_LIMITED
    if torques:
        status |= StatusBits.TORQUE_CHANNELS
    return status


#: every status word the simulator can report, precomputed (IntFlag arithmetic is slow)
_STATUS: dict[tuple[bool, bool, bool, bool], StatusBits] = {
    (r, b, c, t): _status_word(r, b, c, t)
    for r in (False, True)
    for b in (False, True)
    for c in (False, True)
    for t in (False, True)
}


class SimRig(Rig):
    """Simulated master–slave rig (SPEC §1.1).

    ``external_torque_1_nm`` / ``external_torque_2_nm`` add a bench torque (a
    driving motor or a load, [LI] §3.3.4) on top of the limb source; the
    validation experiments use them.
    """

    simulated = True

    def __init__(
        self,
        params: RigParams | None = None,
        limb_source: LimbTorqueSource | None = None,
        dt_s: float = 1e-3,
        *,
        track_energy: bool = False,
    ) -> None:
        super().__init__()
        if not dt_s > 0.0:
            raise ValueError("dt_s must be positive")
        self.params = params if params is not None else RigParams()
        self.physics = RigPhysics(self.params, track_energy=track_energy)
        self.gear_ratios = (self.params.gear_ratio_1, self.params.gear_ratio_2)
        self.supply_voltage_v = self.params.supply_voltage_v
        self.torque_constant_nm_per_a = self.params.torque_constant_nm_per_a
        self.dt_s = dt_s
        self.external_torque_1_nm = 0.0
        self.external_torque_2_nm = 0.0
        self._limb = limb_source
        self._rng = random.Random(self.params.seed)
        self._seq = 0
        self._status = StatusBits.NONE
        self._applied = SAFE_COMMAND
        self._stepping = True
        # rad → counts, motor side quantisation (512 lines × 4)
        self._cpr_1 = COUNTS_PER_MOTOR_REV * self.params.gear_ratio_1 / (2.0 * math.pi)
        self._cpr_2 = COUNTS_PER_MOTOR_REV * self.params.gear_ratio_2 / (2.0 * math.pi)
        self._torque_noise = self.params.torque_noise_nm
        self._current_noise = self.params.current_noise_a
        self._torques = self.params.torque_channels
        p = self.params
        # inertia between the transducer and the hand: handle + passive forearm
        self._jh_1 = p.handle_inertia_kg_m2 + p.limb_inertia_kg_m2_1
        self._jh_2 = p.handle_inertia_kg_m2 + p.limb_inertia_kg_m2_2
        self._tq_1: float | None = 0.0 if self._torques else None
        self._tq_2: float | None = 0.0 if self._torques else None
        self.last_limb_torques: tuple[float, float] = (0.0, 0.0)

    # ------------------------------------------------------------------ API
    @property
    def t_s(self) -> float:
        """Simulated time (s)."""
        return self.physics.t_s

    @property
    def applied(self) -> Command:
        """The command currently applied (what the last ``write`` returned)."""
        return self._applied

    def set_limb_source(self, limb_source: LimbTorqueSource | None) -> None:
        self._limb = limb_source

    # ------------------------------------------------------------- lifecycle
    def deactivate(self) -> None:
        # the safe command is applied at once; it must not advance simulated time
        self._stepping = False
        try:
            super().deactivate()
        finally:
            self._stepping = True

    def finalize(self) -> None:
        self._stepping = False
        try:
            super().finalize()
        finally:
            self._stepping = True

    # -------------------------------------------------------------- per tick
    def _read(self) -> SensorSample:
        ph = self.physics
        i = ph.i
        if self._current_noise:
            i += self._rng.gauss(0.0, self._current_noise)
        self._seq += 1
        return SensorSample(
            seq=self._seq,
            t_s=ph.t_s,
            counts_1=math.floor(ph.theta_1 * self._cpr_1),
            counts_2=math.floor(ph.theta_2 * self._cpr_2),
            loop_current_a=i,
            status=self._status,
            torque_1_nm=self._tq_1,
            torque_2_nm=self._tq_2,
        )

    def _write(self, command: Command) -> Command:
        raw = command.duty
        relay = bool(command.relay_closed)
        bridge = bool(command.bridge_enabled)
        # a disabled bridge applies no duty whatever was asked; PWM duty is within ±1
        duty = (1.0 if raw > 1.0 else (-1.0 if raw < -1.0 else float(raw))) if bridge else 0.0
        if duty == raw:
            applied = command  # already what gets applied: no allocation on the hot path
        else:
            applied = Command(
                duty=duty,
                bridge_enabled=bridge,
                relay_closed=relay,
                clear_fault=command.clear_fault,
            )
        self._applied = applied
        if not self._stepping:
            self._status = _STATUS[relay, bridge, False, self._torques]
            return applied
        ph = self.physics
        if self._limb is not None:
            tl1, tl2 = self._limb.torques(ph.t_s, ph.state)
        else:
            tl1 = tl2 = 0.0
        self.last_limb_torques = (tl1, tl2)
        tau1 = tl1 + self.external_torque_1_nm
        tau2 = tl2 + self.external_torque_2_nm
        ph.step(self.dt_s, duty * self.params.supply_voltage_v, relay, bridge, tau1, tau2)
        info = ph.info
        self._status = _STATUS[relay, bridge, info.current_limited, self._torques]
        if self._torques:
            # transducer at the handle base: torque handed to the shaft by the hand side,
            # i.e. applied torque minus gravity minus the handle/forearm inertial torque
            t1 = tau1 - ph.gravity_torque_nm(1, ph.theta_1) - self._jh_1 * info.accel_1_rad_s2
            t2 = tau2 - ph.gravity_torque_nm(2, ph.theta_2) - self._jh_2 * info.accel_2_rad_s2
            if self._torque_noise:
                t1 += self._rng.gauss(0.0, self._torque_noise)
                t2 += self._rng.gauss(0.0, self._torque_noise)
            self._tq_1, self._tq_2 = t1, t2
        return applied
