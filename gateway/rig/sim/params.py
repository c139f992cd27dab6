"""Typed parameters of the simulated rig (SPEC §1.1 defaults, with sources).

One frozen pydantic model holds every physical constant the simulator uses,
so a run is fully described by ``RigParams.model_dump()`` (it is recorded with
the experiment output). Invalid values are rejected at construction with a
``pydantic.ValidationError`` that names the offending field.

Frame conventions (SPEC §1): each terminal angle is measured in its own frame
so mirror-symmetric motion means θ1 = θ2; SI units throughout.
"""

from __future__ import annotations

import math
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from gateway.rig.base import COUNTS_PER_MOTOR_REV

__all__ = ["RigParams"]


class RigParams(BaseModel):
    """Physical parameters of the two-motor master–slave loop ([LI] Eq. 1, 5, 34–35).

    Side-specific values carry a ``_1`` / ``_2`` suffix (terminal 1 / 2).
    Everything not given by the datasheets or the papers is marked "our choice"
    in its description and is configurable.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    # --- motors: Faulhaber 3863 ... C, 12 V winding ------------------------
    motor_resistance_ohm: float = Field(
        0.16, gt=0, description="Armature resistance R of one motor (Faulhaber 3863 CR datasheet)."
    )
    motor_inductance_h: float = Field(
        45e-6, gt=0, description="Armature inductance L of one motor (Faulhaber 3863 CR datasheet)."
    )
    torque_constant_nm_per_a: float = Field(
        0.0199,
        gt=0,
        description="kM = kE (N·m/A = V·s/rad in SI) (Faulhaber 3863 CR datasheet).",
    )
    rotor_inertia_kg_m2: float = Field(
        1.2e-5, gt=0, description="Rotor inertia, motor side (Faulhaber 3863 CR datasheet)."
    )
    no_load_torque_nm: float = Field(
        6.5e-3,
        ge=0,
        description="Coulomb no-load friction T0, motor side (Faulhaber 3863 CR datasheet).",
    )
    motor_viscous_nm_s_rad: float = Field(
        5.0e-6,
        ge=0,
        description=(
            "Viscous friction, motor side (our choice, ≈0.5e-3 mN·m/rpm: sets the SPEC "
            "no-load figure, slave at 8.9 rad/s with 12 V at 66:1)."
        ),
    )
    friction_guard_rad_s: float = Field(
        0.02,
        gt=0,
        description=(
            "Terminal-side guard band inside which Coulomb friction is linear in ω "
            "([KIM] Fig. 5(a); our choice of width)."
        ),
    )

    # --- gearheads (Faulhaber 38/2) -----------------------------------------
    gear_ratio_1: float = Field(66.0, gt=0, description="Gear ratio N1 ([LI] Table III/IV).")
    gear_ratio_2: float = Field(66.0, gt=0, description="Gear ratio N2 ([LI] Table III/IV).")
    gear_efficiency_1: float = Field(
        0.70, gt=0, le=1, description="Gearhead efficiency η1 ([LI] Table III)."
    )
    gear_efficiency_2: float = Field(
        0.70, gt=0, le=1, description="Gearhead efficiency η2 ([LI] Table III)."
    )
    efficiency_blend_rad_s: float = Field(
        0.05,
        gt=0,
        description=(
            "Velocity scale of the smooth switch between η (motor drives handle) and 1/η "
            "(handle back-drives motor) around zero power (our choice)."
        ),
    )

    # --- loop electrics -----------------------------------------------------
    extra_resistance_ohm: float = Field(
        0.15, ge=0, description="R_extra: bridge, wiring, current sense (our choice)."
    )
    supply_voltage_v: float = Field(12.0, gt=0, description="H-bridge supply U_s ([LI] Eq. 17).")
    current_limit_a: float = Field(
        3.0, gt=0, description="H-bridge current limit ([LI] Table III, LMD18200)."
    )
    diode_drop_v: float = Field(
        0.9,
        ge=0,
        description=(
            "Forward drop of one bridge body diode; a disabled bridge in a closed relay loop "
            "conducts only through two of them into the supply (our choice, LMD18200-order)."
        ),
    )

    # --- terminals: handle and the passive forearm segment -------------------
    handle_inertia_kg_m2: float = Field(
        1.0e-3, ge=0, description="Handle + transducer inertia about the shaft (our choice)."
    )
    handle_lever_m: float = Field(
        0.14, gt=0, description="Handle lever (paper's '14 mm' read as 140 mm; our reading)."
    )
    limb_inertia_kg_m2_1: float = Field(
        0.065, ge=0, description="Forearm+hand inertia about the elbow, side 1 (Winter / de Leva)."
    )
    limb_inertia_kg_m2_2: float = Field(
        0.065, ge=0, description="Forearm+hand inertia about the elbow, side 2 (Winter / de Leva)."
    )
    limb_mass_kg_1: float = Field(1.44, ge=0, description="Forearm+hand mass, side 1 (Winter).")
    limb_mass_kg_2: float = Field(1.44, ge=0, description="Forearm+hand mass, side 2 (Winter).")
    limb_com_m_1: float = Field(
        0.18, ge=0, description="Elbow → forearm+hand COM distance, side 1 (Winter)."
    )
    limb_com_m_2: float = Field(
        0.18, ge=0, description="Elbow → forearm+hand COM distance, side 2 (Winter)."
    )
    gravity_m_s2: float = Field(9.81, ge=0, description="Gravitational acceleration.")
    horizontal_angle_rad: float = Field(
        0.0,
        description=(
            "Terminal angle at which the forearm is horizontal (gravity torque maximal); "
            "τ_grav = m·g·r·cos(θ − θ_h) pulls towards negative θ (our choice)."
        ),
    )

    # --- sensing --------------------------------------------------------------
    torque_channels: bool = Field(
        False, description="Simulate the handle-base torque transducers ([LI] Table III)."
    )
    torque_noise_nm: float = Field(
        0.005, ge=0, description="Torque transducer noise, 1σ (our choice, ~0.25 % of 2 N·m)."
    )
    current_noise_a: float = Field(
        0.0, ge=0, description="Loop current measurement noise, 1σ (our choice)."
    )
    seed: int = Field(0, description="Seed of every random stream in the simulator.")

    # --- integration ----------------------------------------------------------
    substeps: int = Field(
        2,
        ge=1,
        le=64,
        description=(
            "Physics sub-steps per control tick. The linear core is integrated exactly (ZOH); "
            "sub-steps only refresh the held nonlinear terms (friction, efficiency, gravity)."
        ),
    )

    # --- derived quantities -----------------------------------------------------
    @property
    def loop_resistance_ohm(self) -> float:
        """R_loop = 2R + R_extra ([LI] Eq. 5 plus the bridge and wiring)."""
        return 2.0 * self.motor_resistance_ohm + self.extra_resistance_ohm

    @property
    def loop_inductance_h(self) -> float:
        """L_loop = 2L ([LI] Eq. 5)."""
        return 2.0 * self.motor_inductance_h

    def gear_ratio(self, side: int) -> float:
        return self.gear_ratio_1 if side == 1 else self.gear_ratio_2

    def gear_efficiency(self, side: int) -> float:
        return self.gear_efficiency_1 if side == 1 else self.gear_efficiency_2

    def terminal_inertia_kg_m2(self, side: int) -> float:
        """J_k = J_rotor·N_k² + J_handle + J_limb,k (SPEC §1.1)."""
        n = self.gear_ratio(side)
        limb = self.limb_inertia_kg_m2_1 if side == 1 else self.limb_inertia_kg_m2_2
        return self.rotor_inertia_kg_m2 * n * n + self.handle_inertia_kg_m2 + limb

    def terminal_viscous_nm_s_rad(self, side: int) -> float:
        """Motor-side viscous friction reflected to the terminal: b·N²."""
        n = self.gear_ratio(side)
        return self.motor_viscous_nm_s_rad * n * n

    def gravity_torque_amplitude_nm(self, side: int) -> float:
        """m·g·r of the passive forearm on side ``side``."""
        if side == 1:
            return self.limb_mass_kg_1 * self.gravity_m_s2 * self.limb_com_m_1
        return self.limb_mass_kg_2 * self.gravity_m_s2 * self.limb_com_m_2

    def passive_coupling_nm_s_rad(self) -> float:
        """(kE·N1)(kE·N2)/R_loop: damping between the handles with e_sup = 0 (SPEC §1.1)."""
        k = self.torque_constant_nm_per_a
        return k * self.gear_ratio_1 * k * self.gear_ratio_2 / self.loop_resistance_ohm

    def counts_per_handle_rev(self, side: int) -> float:
        """Encoder counts per handle revolution: 2048·N (135,168 at 66:1, SPEC §1.1)."""
        return COUNTS_PER_MOTOR_REV * self.gear_ratio(side)

    def counts_to_rad(self, side: int) -> float:
        """Handle angle of one encoder count on side ``side`` (rad)."""
        return 2.0 * math.pi / self.counts_per_handle_rev(side)

    # --- convenient variants -------------------------------------------------------
    def without_limbs(self, **changes: Any) -> RigParams:
        """Bench configuration ([LI] §3.3.4): no forearms on the handles."""
        update: dict[str, Any] = {
            "limb_inertia_kg_m2_1": 0.0,
            "limb_inertia_kg_m2_2": 0.0,
            "limb_mass_kg_1": 0.0,
            "limb_mass_kg_2": 0.0,
        }
        update.update(changes)
        return self.with_changes(**update)

    def with_changes(self, **changes: Any) -> RigParams:
        """A validated copy with ``changes`` applied (``model_copy`` skips validation)."""
        data = self.model_dump()
        data.update(changes)
        return RigParams.model_validate(data)

    def mirrored(self) -> RigParams:
        """The same rig with sides 1 and 2 swapped (for mirror-symmetry tests)."""
        data = self.model_dump()
        for base in (
            "gear_ratio",
            "gear_efficiency",
            "limb_inertia_kg_m2",
            "limb_mass_kg",
            "limb_com_m",
        ):
            data[f"{base}_1"], data[f"{base}_2"] = data[f"{base}_2"], data[f"{base}_1"]
        return RigParams.model_validate(data)
