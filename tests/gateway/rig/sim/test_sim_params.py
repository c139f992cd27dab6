"""RigParams: SPEC §1.1 defaults, derived figures and validation naming the field."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from gateway.rig.sim.params import RigParams


def test_defaults_are_the_spec_table() -> None:
    p = RigParams()
    assert p.motor_resistance_ohm == 0.16
    assert p.motor_inductance_h == 45e-6
    assert p.torque_constant_nm_per_a == 0.0199
    assert p.rotor_inertia_kg_m2 == 1.2e-5
    assert p.no_load_torque_nm == 6.5e-3
    assert (p.gear_ratio_1, p.gear_ratio_2) == (66.0, 66.0)
    assert (p.gear_efficiency_1, p.gear_efficiency_2) == (0.7, 0.7)
    assert p.extra_resistance_ohm == 0.15
    assert p.supply_voltage_v == 12.0
    assert p.current_limit_a == 3.0
    assert p.limb_inertia_kg_m2_1 == 0.065
    assert p.limb_mass_kg_1 == 1.44
    assert p.limb_com_m_1 == 0.18
    assert p.handle_lever_m == 0.14


def test_every_field_has_a_source() -> None:
    for name, field in RigParams.model_fields.items():
        assert field.description, name


def test_derived_figures() -> None:
    p = RigParams()
    assert p.loop_resistance_ohm == pytest.approx(0.47)
    assert p.loop_inductance_h == pytest.approx(90e-6)
    # SPEC §1.1: passive coupling (kE·N)²/R_loop ≈ 3.7 N·m·s/rad (5.4 without R_extra)
    assert p.passive_coupling_nm_s_rad() == pytest.approx(3.7, rel=0.02)
    assert p.with_changes(extra_resistance_ohm=0.0).passive_coupling_nm_s_rad() == pytest.approx(
        5.4, rel=0.02
    )
    assert p.counts_per_handle_rev(1) == 135_168
    assert p.terminal_inertia_kg_m2(1) == pytest.approx(1.2e-5 * 66**2 + 1e-3 + 0.065)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("rotor_inertia_kg_m2", -1e-5),
        ("handle_inertia_kg_m2", -1e-3),
        ("limb_inertia_kg_m2_1", -0.065),
        ("limb_inertia_kg_m2_2", -0.065),
        ("gear_efficiency_1", 0.0),
        ("gear_efficiency_2", 1.2),
        ("gear_efficiency_1", -0.7),
        ("gear_ratio_1", 0.0),
        ("gear_ratio_2", -43.0),
        ("motor_resistance_ohm", 0.0),
        ("current_limit_a", -3.0),
        ("substeps", 0),
    ],
)
def test_bad_config_is_rejected_naming_the_field(field: str, value: float) -> None:
    with pytest.raises(ValidationError) as err:
        RigParams(**{field: value})
    errors = err.value.errors()
    assert [e["loc"] for e in errors] == [(field,)]
    assert field in str(err.value)


def test_efficiency_of_one_is_allowed() -> None:
    assert RigParams(gear_efficiency_1=1.0).gear_efficiency_1 == 1.0


def test_unknown_field_rejected_and_frozen() -> None:
    with pytest.raises(ValidationError, match="gear_ratio_3"):
        RigParams(gear_ratio_3=66.0)  # type: ignore[call-arg]
    p = RigParams()
    with pytest.raises(ValidationError):
        p.gear_ratio_1 = 43.0  # type: ignore[misc]


def test_with_changes_validates_and_mirrored_swaps_sides() -> None:
    with pytest.raises(ValidationError, match="gear_ratio_2"):
        RigParams().with_changes(gear_ratio_2=0.0)
    p = RigParams(gear_ratio_1=66.0, gear_ratio_2=43.0, gear_efficiency_2=0.8, limb_mass_kg_1=2.0)
    m = p.mirrored()
    assert (m.gear_ratio_1, m.gear_ratio_2) == (43.0, 66.0)
    assert (m.gear_efficiency_1, m.gear_efficiency_2) == (0.8, 0.7)
    assert (m.limb_mass_kg_1, m.limb_mass_kg_2) == (1.44, 2.0)
    assert m.mirrored() == p
    bench = p.without_limbs()
    assert bench.limb_inertia_kg_m2_1 == bench.limb_mass_kg_2 == 0.0
