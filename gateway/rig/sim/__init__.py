"""Built-in simulator: rig physics (SPEC §1.1) behind the :class:`~gateway.rig.base.Rig` lifecycle.

``params`` (typed parameters with sources), ``physics`` (ZOH integrator of the
loop and both terminals), ``rig`` (:class:`SimRig`: quantised sensing, relay,
bridge, current limit). The virtual subject lives in ``subject``.
"""

from gateway.rig.sim.params import RigParams
from gateway.rig.sim.physics import EnergyLedger, PhysicsState, RigPhysics, StepInfo
from gateway.rig.sim.rig import LimbTorqueSource, SimRig

__all__ = [
    "EnergyLedger",
    "LimbTorqueSource",
    "PhysicsState",
    "RigParams",
    "RigPhysics",
    "SimRig",
    "StepInfo",
]
