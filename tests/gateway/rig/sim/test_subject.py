"""Virtual subject (SPEC §9): determinism, force sharing, mirroring, caps, learning."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import pytest
from pydantic import ValidationError

from gateway.rig.sim.params import RigParams
from gateway.rig.sim.subject import (
    LearnedParams,
    SubjectConfig,
    VirtualSubject,
    active_terminal,
    gravity_from_params,
    share_drive,
)
from training.reference import Reference, generate_reference
from training.schemas import TaskParameters

MODES = ("passive-driven", "active-assisted", "active-resisted")
DT = 1e-3
#: No aim drift, so the sign of the drive during a ramp is that of the lag we impose.
STEADY = {"aim_drift_initial_deg": 0.0, "aim_drift_final_deg": 0.0}


@dataclass
class State:
    """Duck-typed stand-in for PhysicsState (what the subject reads)."""

    theta_1_rad: float = 0.0
    omega_1_rad_s: float = 0.0
    theta_2_rad: float = 0.0
    omega_2_rad_s: float = 0.0


@pytest.fixture(scope="module")
def ref() -> Reference:
    # One period: 2 s lead-in, ramp 0 → 24° at 8 °/s (3 s), dwell, ramp down, dwell.
    return generate_reference(TaskParameters(peaks_deg=[24.0], duration_s=10.0, lead_in_s=2.0))


def lagging_run(
    subject: VirtualSubject,
    ref: Reference,
    mode: str = "active-assisted",
    direction: str = "left-to-right",
    pattern: str = "bimanual",
    lag_deg: float = 1.0,
    n: int | None = None,
) -> list[tuple[float, float]]:
    """Feed the subject handles that trail the reference by ``lag_deg`` (mirror motion)."""
    subject.set_task(ref, mode, direction, pattern, t_start_s=0.0)
    lag = math.radians(lag_deg)
    out = []
    for i in range(len(ref) if n is None else n):
        th = float(ref.theta_ref_rad[i]) - lag * (1.0 if ref.omega_ref_rad_s[i] >= 0 else -1.0)
        w = float(ref.omega_ref_rad_s[i])
        out.append(subject.torques(i * DT, State(th, w, th, w)))
    return out


def up_ramp_ticks(ref: Reference) -> range:
    # Well inside the rising ramp (2 s lead-in, 3 s ramp), past the corner.
    return range(3000, 4500, 50)


# --- determinism -------------------------------------------------------------
def test_same_seed_same_torques(ref: Reference) -> None:
    runs = []
    for _ in range(2):
        s = VirtualSubject(SubjectConfig(seed=7), gravity_torque=gravity_from_params(RigParams()))
        first = lagging_run(s, ref)
        s.end_task()
        second = lagging_run(s, ref, mode="active-resisted")
        runs.append(first + second)
    assert runs[0] == runs[1]
    other = VirtualSubject(SubjectConfig(seed=8), gravity_torque=gravity_from_params(RigParams()))
    assert lagging_run(other, ref) != runs[0][: len(ref)]


def test_consecutive_tasks_draw_fresh_noise(ref: Reference) -> None:
    s = VirtualSubject(SubjectConfig(seed=1, learning_tau_tasks=1e9))  # no learning
    a = lagging_run(s, ref)
    s.end_task()
    b = lagging_run(s, ref)
    assert a != b


# --- force sharing (SPEC §4) -----------------------------------------------------
def test_assisted_helper_pushes_with_the_active_limb(ref: Reference) -> None:
    s = VirtualSubject(SubjectConfig(seed=0, **STEADY))
    s.set_task(ref, "active-assisted", "left-to-right", "bimanual", t_start_s=0.0)
    lag = math.radians(3.0)
    share = s.config.assist_share
    for i in range(len(ref)):
        th = float(ref.theta_ref_rad[i]) - lag
        w = float(ref.omega_ref_rad_s[i])
        tau = s.torques(i * DT, State(th, w, th, w))
        if i in up_ramp_ticks(ref):
            b = s.breakdown
            assert b.drive_nm > 0.0
            assert b.voluntary_1_nm > 0.0 and b.voluntary_2_nm > 0.0  # same direction
            assert b.voluntary_2_nm == pytest.approx(share * b.drive_nm)
            assert b.voluntary_1_nm + b.voluntary_2_nm == pytest.approx(b.drive_nm)
            assert tau[0] > 0.0 and tau[1] > 0.0


def test_resisted_helper_pushes_against_the_motion(ref: Reference) -> None:
    s = VirtualSubject(SubjectConfig(seed=0, **STEADY))
    s.set_task(ref, "active-resisted", "left-to-right", "bimanual", t_start_s=0.0)
    lag = math.radians(3.0)
    for i in range(len(ref)):
        th = float(ref.theta_ref_rad[i]) - lag
        w = float(ref.omega_ref_rad_s[i])
        tau = s.torques(i * DT, State(th, w, th, w))
        if i in up_ramp_ticks(ref):
            b = s.breakdown
            assert b.voluntary_2_nm < 0.0 < b.voluntary_1_nm  # opposite directions
            assert b.voluntary_1_nm + b.voluntary_2_nm == pytest.approx(b.drive_nm)
            assert tau[1] < 0.0 < tau[0]


def test_passive_driven_other_limb_is_limp(ref: Reference) -> None:
    cfg = SubjectConfig(seed=0)
    s = VirtualSubject(cfg)  # no gravity: the limp limb's torque is its passive tone only
    s.set_task(ref, "passive-driven", "right-to-left", "bimanual", t_start_s=0.0)
    rest = 0.5 * (float(ref.theta_ref_rad.min()) + float(ref.theta_ref_rad.max()))
    for i in up_ramp_ticks(ref):
        th = float(ref.theta_ref_rad[i])
        w = float(ref.omega_ref_rad_s[i])
        tau = s.torques(i * DT, State(th, w, th, w))
        assert s.breakdown.voluntary_1_nm == 0.0  # left limb is the limp one here
        limp = -cfg.limp_stiffness_nm_rad * (th - rest) - cfg.limp_damping_nm_s_rad * w
        assert tau[0] == pytest.approx(limp)


def test_share_drive_conserves_the_drive() -> None:
    for mode in MODES:
        for drive in (-2.0, 0.0, 1.5):
            a, h = share_drive(mode, drive, 0.1, 0.4, 0.6, 0.03)
            assert a + h == pytest.approx(drive)
    assert share_drive("passive-driven", 1.0, 0.1, 0.4, 0.6, 0.03) == (1.0, 0.0)
    _, h = share_drive("active-resisted", 1.0, -0.2, 0.4, 0.6, 0.03)
    assert h > 0.0  # moving down: resistance pushes up


# --- direction and pattern -----------------------------------------------------------
@pytest.mark.parametrize("mode", MODES)
def test_direction_swap_mirrors(ref: Reference, mode: str) -> None:
    grav = gravity_from_params(RigParams())
    left = lagging_run(
        VirtualSubject(SubjectConfig(seed=3), gravity_torque=grav),
        ref,
        mode,
        "left-to-right",
        n=6000,
    )
    right = lagging_run(
        VirtualSubject(SubjectConfig(seed=3), gravity_torque=grav),
        ref,
        mode,
        "right-to-left",
        n=6000,
    )
    assert [(b, a) for a, b in left] == right
    assert any(a != b for a, b in left)  # the roles do differ


def test_active_terminal_convention() -> None:
    assert active_terminal("left-to-right") == 1  # terminal 1 = left handle
    assert active_terminal("right-to-left") == 2
    with pytest.raises(ValueError):
        active_terminal("up-to-down")


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("direction", ["left-to-right", "right-to-left"])
def test_unilateral_free_handle_gets_no_limb_torque(
    ref: Reference, mode: str, direction: str
) -> None:
    s = VirtualSubject(SubjectConfig(seed=2), gravity_torque=gravity_from_params(RigParams()))
    taus = lagging_run(s, ref, mode, direction, "unilateral", lag_deg=3.0)
    free = 1 if direction == "left-to-right" else 0
    assert all(t[free] == 0.0 for t in taus)
    assert any(t[1 - free] != 0.0 for t in taus)


def test_unilateral_helper_on_free_handle(ref: Reference) -> None:
    s = VirtualSubject(SubjectConfig(seed=2, helper_on_free_handle=True))
    taus = lagging_run(s, ref, "active-resisted", "left-to-right", "unilateral")
    assert any(t[1] < 0.0 for t in taus[3000:4500])  # a second person resists


# --- caps and impairment -----------------------------------------------------------------
def test_torque_caps_respected(ref: Reference) -> None:
    cfg = SubjectConfig(seed=0, torque_cap_nm=2.0, impaired_side="right", weakness_cap_scale=0.3)
    s = VirtualSubject(cfg)
    s.set_task(ref, "active-assisted", "left-to-right", "bimanual", t_start_s=0.0)
    worst = [0.0, 0.0]
    for i in range(0, len(ref), 10):
        # Handles far from the target in both directions: the drive saturates.
        th = math.radians(60.0) if (i // 1000) % 2 else math.radians(-40.0)
        tau = s.torques(i * DT, State(th, 0.0, th, 0.0))
        b = s.breakdown
        worst[0] = max(worst[0], abs(tau[0] - b.passive_1_nm))
        worst[1] = max(worst[1], abs(tau[1] - b.passive_2_nm))
    assert worst[0] == pytest.approx(2.0)  # saturated at the healthy cap ...
    assert worst[1] == pytest.approx(0.6)  # ... and at the weak limb's scaled cap


def test_spasticity_resists_fast_stretch_only(ref: Reference) -> None:
    cfg = SubjectConfig(
        seed=0,
        impaired_side="right",
        spasticity_gain_nm_s_rad=2.0,
        spasticity_threshold_rad_s=0.3,
        spasticity_cap_nm=1.0,
    )
    s = VirtualSubject(cfg)
    s.set_task(ref, "passive-driven", "left-to-right", "bimanual", t_start_s=0.0)
    s.torques(0.0, State())
    assert s.breakdown.passive_2_nm == pytest.approx(
        -cfg.limp_stiffness_nm_rad * (0.0 - s._rest)
    )  # slow: tone only
    s.torques(DT, State(0.0, 0.5, 0.0, 0.5))
    spastic = s.breakdown.passive_2_nm - (
        -cfg.limp_stiffness_nm_rad * (0.0 - s._rest) - cfg.limp_damping_nm_s_rad * 0.5
    )
    assert spastic == pytest.approx(-2.0 * 0.2)
    s.torques(2 * DT, State(0.0, -5.0, 0.0, -5.0))
    assert s.breakdown.passive_1_nm == 0.0  # the healthy, active left limb: no passive part
    spastic = s.breakdown.passive_2_nm - (
        -cfg.limp_stiffness_nm_rad * (0.0 - s._rest) - cfg.limp_damping_nm_s_rad * -5.0
    )
    assert spastic == pytest.approx(1.0)  # capped, opposing the (negative) motion


def test_impairment_needs_a_side() -> None:
    with pytest.raises(ValidationError):
        SubjectConfig(weakness_cap_scale=0.5)
    with pytest.raises(ValidationError):
        SubjectConfig(visual_delay_initial_s=0.9)
    with pytest.raises(ValidationError):
        SubjectConfig(unknown_field=1)  # type: ignore[call-arg]


def test_bad_roles_rejected(ref: Reference) -> None:
    s = VirtualSubject()
    with pytest.raises(ValueError):
        s.set_task(ref, "sideways", "left-to-right", "bimanual")
    with pytest.raises(ValueError):
        s.set_task(ref, "active-assisted", "left-to-right", "trimanual")


# --- learning ---------------------------------------------------------------------
def test_learned_parameters_improve_and_saturate() -> None:
    s = VirtualSubject(SubjectConfig())
    p = [s.learned_params(n) for n in range(0, 40)]
    for a, b in itertools.pairwise(p):
        assert b.visual_delay_s <= a.visual_delay_s
        assert b.visual_gain >= a.visual_gain
        assert b.aim_drift_rad <= a.aim_drift_rad
        assert b.motor_noise_cv <= a.motor_noise_cv
        assert b.friction_ff >= a.friction_ff
    cfg = s.config
    assert p[0].visual_delay_s == pytest.approx(cfg.visual_delay_initial_s)
    assert p[-1].visual_delay_s == pytest.approx(cfg.visual_delay_final_s, abs=1e-3)
    assert 0.1 <= p[0].visual_delay_s <= 0.2 and 0.1 <= p[-1].visual_delay_s <= 0.2


def test_end_task_counts_practice(ref: Reference) -> None:
    s = VirtualSubject(SubjectConfig(tasks_done_initial=2))
    s.end_task()  # no task running: not practice
    assert s.tasks_done == 2
    lagging_run(s, ref, n=10)
    s.end_task()
    assert s.tasks_done == 3
    assert isinstance(s.learned, LearnedParams) and s.learned.tasks_done == 3


def test_idle_subject_holds_posture() -> None:
    s = VirtualSubject(SubjectConfig())
    s.torques(0.0, State(0.3, 0.0, 0.3, 0.0))  # captures the hold posture
    tau = s.torques(DT, State(0.25, 0.0, 0.25, 0.0))
    assert tau[0] > 0.0 and tau[1] > 0.0  # pulled back up towards 0.3 rad
