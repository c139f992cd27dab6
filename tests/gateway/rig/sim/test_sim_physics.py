"""RigPhysics: SPEC §1.1 sanity figures, energy balance, mirror symmetry, convergence."""

from __future__ import annotations

import math

import pytest

from gateway.rig.sim.params import RigParams
from gateway.rig.sim.physics import PhysicsState, RigPhysics

DT = 1e-3
#: a handle this heavy does not move during a test: it stands for "held still"
HELD = 1e6


def _run_mixed(physics: RigPhysics, ticks: int = 3000) -> list[tuple[float, ...]]:
    """A scenario exercising every regime: bridge, current limit, relay open, diode mode."""
    out: list[tuple[float, ...]] = []
    for k in range(ticks):
        t = k * DT
        relay = not (1200 <= k < 1500)
        bridge = k < 2400
        physics.step(
            DT,
            3.0 * math.sin(2 * math.pi * 1.3 * t),
            relay,
            bridge,
            2.0 * math.sin(2 * math.pi * 0.7 * t) + 1.5,
            -0.5 * math.cos(2 * math.pi * 0.5 * t) + 1.2,
        )
        s = physics.state
        out.append((s.i_a, s.theta_1_rad, s.omega_1_rad_s, s.theta_2_rad, s.omega_2_rad_s))
    return out


def test_sanity_slave_no_load_speed() -> None:
    """SPEC §1.1: slave no-load speed ≈ 8.9 rad/s at 12 V and 66:1 (master held)."""
    ph = RigPhysics(RigParams().without_limbs(limb_inertia_kg_m2_1=HELD))
    for _ in range(3000):
        ph.step(DT, 12.0, True, True, 0.0, 0.0)
    assert ph.omega_2 == pytest.approx(8.9, rel=0.02)
    assert abs(ph.omega_1) < 1e-4
    assert not ph.info.current_limited


def test_sanity_passive_coupling() -> None:
    """SPEC §1.1: with e_sup = 0 the handles are coupled by (kE·N)²/R_loop ≈ 3.7 N·m·s/rad."""
    p = RigParams().without_limbs(limb_inertia_kg_m2_1=HELD, limb_inertia_kg_m2_2=HELD)
    ph = RigPhysics(p)
    ph.set_state(PhysicsState(omega_1_rad_s=0.5))  # master moves, slave held
    for _ in range(50):
        ph.step(DT, 0.0, True, True, 0.0, 0.0)
    k, n = p.torque_constant_nm_per_a, p.gear_ratio_1
    coupling = n * k * ph.i / (ph.omega_1 - ph.omega_2)  # ideal-gear torque per rad/s of gap
    assert coupling == pytest.approx(3.7, rel=0.02)


def test_sanity_max_slave_torque_at_current_limit() -> None:
    """SPEC §1.1: max slave torque at 3 A ≈ η·N·kM·3 A ≈ 2.8 N·m (slave driving)."""
    p = RigParams().without_limbs(limb_inertia_kg_m2_1=HELD, limb_inertia_kg_m2_2=HELD)
    ph = RigPhysics(p)
    ph.set_state(PhysicsState(omega_2_rad_s=0.5))  # slow forward motion: motor drives
    for _ in range(20):
        ph.step(DT, 12.0, True, True, 0.0, 0.0)
    assert ph.info.current_limited
    assert ph.i == 3.0
    assert ph.info.motor_torque_2_nm == pytest.approx(2.8, rel=0.03)


def test_current_never_exceeds_bridge_limit_when_the_bridge_can_hold_it() -> None:
    ph = RigPhysics(RigParams())
    for k in range(500):
        ph.step(DT, 12.0 if k % 200 < 100 else -12.0, True, True, 0.0, 0.0)
        assert abs(ph.i) <= 3.0  # exactly: the supervisor trips on anything above


def test_gear_efficiency_acts_in_the_direction_of_power_flow() -> None:
    """[LI] Eq. 1: back-driven master needs N·T_M/η, the driving slave delivers η·N·T_M."""
    p = RigParams().without_limbs(limb_inertia_kg_m2_1=HELD, limb_inertia_kg_m2_2=HELD)
    ph = RigPhysics(p)
    ph.set_state(PhysicsState(omega_1_rad_s=1.0, omega_2_rad_s=1.0))
    for _ in range(20):
        ph.step(DT, 1.0, True, True, 0.0, 0.0)
    ideal = p.gear_ratio_1 * p.torque_constant_nm_per_a * ph.i
    assert ph.i > 0
    assert ph.info.motor_torque_1_nm == pytest.approx(-ideal / 0.7, rel=1e-6)
    assert ph.info.motor_torque_2_nm == pytest.approx(ideal * 0.7, rel=1e-6)
    # at zero velocity the blend is at its midpoint: no gear loss, no discontinuity
    ph.set_state(PhysicsState(i_a=1.0))
    ph.step(DT, 0.0, True, True, 0.0, 0.0)
    assert abs(ph.info.motor_torque_2_nm) <= p.gear_ratio_2 * p.torque_constant_nm_per_a * 1.0


def test_energy_balance_within_one_percent() -> None:
    """Energy in − dissipated = change in stored (magnetic + kinetic), every regime."""
    ph = RigPhysics(RigParams(), track_energy=True)
    e0 = ph.stored_energy_j()
    _run_mixed(ph)
    led = ph.energy
    gross_in = abs(led.supply_j) + abs(led.limb_1_j) + abs(led.limb_2_j) + abs(led.gravity_j)
    imbalance = led.sources_j - led.dissipated_j - (ph.stored_energy_j() - e0)
    assert gross_in > 1.0
    assert abs(imbalance) < 0.01 * gross_in
    # every sink is a sink
    for sink in (led.resistive_j, led.viscous_j, led.coulomb_j, led.gear_j, led.relay_j):
        assert sink >= -1e-9


def test_mirror_symmetry() -> None:
    """Swapping the sides (gears, limbs, torques) mirrors the run: i and e change sign."""
    p = RigParams(gear_ratio_1=66.0, gear_ratio_2=43.0, gear_efficiency_2=0.8, limb_mass_kg_1=1.2)
    a, b = RigPhysics(p), RigPhysics(p.mirrored())
    for k in range(1500):
        t = k * DT
        e = 2.0 * math.sin(2 * math.pi * 2.0 * t)
        t1, t2 = 1.5 * math.sin(2 * math.pi * 0.8 * t) + 1.0, 0.8
        a.step(DT, e, True, True, t1, t2)
        b.step(DT, -e, True, True, t2, t1)
        assert b.i == pytest.approx(-a.i, abs=1e-9)
        assert b.theta_1 == pytest.approx(a.theta_2, abs=1e-9)
        assert b.omega_2 == pytest.approx(a.omega_1, abs=1e-9)


def test_relay_open_disconnects_the_motors() -> None:
    p = RigParams().without_limbs()
    ph = RigPhysics(p, track_energy=True)
    ph.set_state(PhysicsState(i_a=2.0))
    ph.step(DT, 12.0, False, True, 1.0, 0.0)
    assert ph.i == 0.0
    assert ph.energy.relay_j == pytest.approx(0.5 * p.loop_inductance_h * 4.0)
    for _ in range(200):
        ph.step(DT, 12.0, False, True, 1.0, 0.0)
    assert ph.omega_1 > 1.0  # pushed handle moves freely
    assert ph.omega_2 == 0.0 and ph.theta_2 == 0.0  # the other does not follow


def test_disabled_bridge_conducts_only_above_the_diode_clamp() -> None:
    p = RigParams().without_limbs(limb_inertia_kg_m2_1=HELD, limb_inertia_kg_m2_2=HELD)
    k, n = p.torque_constant_nm_per_a, p.gear_ratio_1
    clamp = p.supply_voltage_v + 2 * p.diode_drop_v
    slow = RigPhysics(p)
    slow.set_state(PhysicsState(omega_1_rad_s=0.9 * clamp / (k * n)))
    slow.step(DT, 12.0, True, False, 0.0, 0.0)
    assert slow.i == 0.0 and not slow.info.conducting
    fast = RigPhysics(p)
    fast.set_state(PhysicsState(omega_1_rad_s=1.2 * clamp / (k * n)))
    fast.step(DT, 0.0, True, False, 0.0, 0.0)
    assert fast.info.conducting and fast.i > 0.0
    assert fast.info.p_sup_mean_w < 0.0  # the current charges the supply


def test_stiff_loop_is_stable_with_one_substep() -> None:
    """L/R ≈ 0.2 ms ≪ 1 ms tick: the exact ZOH core stays bounded with a single sub-step."""
    ph = RigPhysics(RigParams(substeps=1).without_limbs())
    for k in range(2000):
        ph.step(DT, 12.0 if (k // 7) % 2 else -12.0, True, True, 0.0, 0.0)
        assert abs(ph.i) <= 3.0 + 1e-9
        assert abs(ph.omega_1) < 20 and abs(ph.omega_2) < 20


@pytest.mark.parametrize("substeps", [1, 2])
def test_convergence_halving_the_substep(substeps: int) -> None:
    """Halving the step changes a smooth run's figures by < 1 %."""

    def run(n: int) -> tuple[float, float]:
        ph = RigPhysics(RigParams(substeps=n))
        peak_i = 0.0
        for k in range(2000):
            t = k * DT
            # a simple tracking law stands in for the controller: e_sup ∝ velocity gap
            e = 0.096 * 12.0 * (ph.omega_1 - ph.omega_2) + 2.0 * 12.0 * (ph.theta_1 - ph.theta_2)
            ph.step(DT, e, True, True, 2.5 + 1.5 * math.sin(2 * math.pi * t), -0.5)
            peak_i = max(peak_i, abs(ph.i))
        return ph.theta_2, peak_i

    coarse, fine = run(substeps), run(2 * substeps)
    for c, f in zip(coarse, fine, strict=True):
        assert c == pytest.approx(f, rel=0.01)
