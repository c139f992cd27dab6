"""Virtual subject for the simulator (SPEC §9): two limbs that track the task.

The subject is a :class:`LimbTorqueSource`: once per 1 ms tick the simulator
asks it for the handle-side torques of the two limbs. Handle/terminal 1 is the
**left** handle, terminal 2 the **right** handle (our choice, used everywhere in
this module and in :mod:`gateway.rig.sim.interactive`).

Model (every number configurable in :class:`SubjectConfig`; "our choice"
unless cited):

* **Plan.** The display shows the reference band up to 1 s ahead (SPEC §5), so
  the subject plans from the visible reference: the centre line is shifted
  forward by an *anticipation lead* and smoothed by a critically damped
  second-order filter (humans round the trapezoid's corners). The centre line
  is not drawn, so the subject's aim wanders around it: an Ornstein–Uhlenbeck
  *aim drift* (attention, estimating the centre between two lines), softly
  bounded by the band edges the subject does see.
* **Inner loop.** The central drive of the two limbs together is an
  equilibrium-point impedance about the commanded trajectory θ_c, acting on the
  mean handle angle with zero delay (muscle intrinsic stiffness and damping plus
  short-latency reflexes lumped), plus an internal-model feedforward
  (inertia × planned acceleration and a learned fraction of the rig's friction).
* **Visual loop.** θ_c is corrected by the *delayed* visual error between the
  reference and the handle the subject sees (mean of the two handles; both are
  drawn live): proportional + integral, delay 180 ms → 150 ms with practice
  (our choice within the 100–200 ms SPEC §9 range).
* **Motor noise.** Each limb's active torque gets band-limited Gaussian noise
  with standard deviation ``cv·|command| + floor`` (signal-dependent noise,
  Harris & Wolpert 1998). Seeded per task: same seed, same torques.
* **Gravity.** The rig physics owns the forearm's gravity load (SPEC §1.1,
  τ_grav,k); an active limb compensates it with an imperfect gain; a limp limb
  rests on an arm support (configurable fraction of its weight carried).
* **Force sharing** (SPEC §4): the *active* limb is the one named by the
  control direction (left-to-right → left limb, terminal 1).

  - passive-driven: the active (healthy) limb produces the whole drive; the
    other limb is limp (passive tone about its rest posture only);
  - active-assisted: the helper limb adds ``assist_share`` of the drive in the
    same direction as the active limb;
  - active-resisted: the helper pushes against the planned motion with
    ``resist_torque_nm`` (smooth sign of the planned velocity); the active limb
    supplies the drive plus that resistance.
  - unilateral: only the active limb holds a handle; the other handle is free
    (zero limb torque), unless ``helper_on_free_handle`` models a second
    person loading it as in [LI] §4.3 (training No. 3).
* **Positioning.** Between tasks, and while a reference does not move (the
  runner's "bring both handles to the start angle" hold), both handles are held
  actively in every mode and pattern (the therapist places a limp or free
  handle, as on the real rig), and the aim has no drift. Whenever two handles
  are held actively, each arm also holds its own handle: a differential
  stiffness (with integral) about the pair's mean, which sums to zero, vanishes
  while the loop mirrors the handles and closes their gap when the loop is
  open (between tasks, after a fault).
* **Impairment** (``impaired_side``): weakness scales that limb's torque cap;
  spasticity adds velocity-dependent resistance above a velocity threshold.
* **Learning**: after each task (``end_task``) the delay, visual gains, aim
  drift, motor noise, friction feedforward and anticipation move along a
  saturating exponential of the number of tasks done.
* **Impairment and practice across sessions** (``impairment_level``,
  ``prior_sessions``): an impaired subject's aim wanders more and its motor
  noise is larger, by an excess that falls with the sessions done before this
  one along a saturating exponential towards a floor (``impairment_floor``
  of the excess never goes). So a batch of sessions, each run with
  ``prior_sessions`` one higher, tracks better session after session: the
  progress the controller and the metrics then show is produced, not drawn.

``torques`` runs in the real-time thread: it uses pure Python floats, lists
precomputed by :meth:`VirtualSubject.set_task` and a ring buffer; no numpy and
no allocation beyond the returned tuple.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal, Protocol

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

__all__ = [
    "ACTIVE_TERMINAL",
    "HandleState",
    "LearnedParams",
    "LimbPair",
    "ReferenceLike",
    "SubjectConfig",
    "TorqueBreakdown",
    "VirtualSubject",
    "active_terminal",
    "gravity_from_params",
    "mode_value",
    "share_drive",
]

#: Which terminal carries the limb that provides the active force, per control
#: direction. Terminal 1 is the left handle, terminal 2 the right handle.
ACTIVE_TERMINAL: dict[str, int] = {"left-to-right": 1, "right-to-left": 2}

_MODES = ("passive-driven", "active-assisted", "active-resisted")
_PATTERNS = ("bimanual", "unilateral")


class HandleState(Protocol):
    """What the subject reads of the rig state (a subset of ``PhysicsState``)."""

    @property
    def theta_1_rad(self) -> float: ...
    @property
    def omega_1_rad_s(self) -> float: ...
    @property
    def theta_2_rad(self) -> float: ...
    @property
    def omega_2_rad_s(self) -> float: ...


class ReferenceLike(Protocol):
    """What the subject reads of ``training.reference.Reference``."""

    @property
    def t_s(self) -> Any: ...
    @property
    def theta_ref_rad(self) -> Any: ...


def mode_value(value: object) -> str:
    """Plain string of a mode/direction/pattern given as a str or a StrEnum."""
    raw = getattr(value, "value", value)
    return str(raw)


def active_terminal(direction: object) -> int:
    """Terminal (1 = left, 2 = right) of the limb that provides the active force."""
    key = mode_value(direction)
    try:
        return ACTIVE_TERMINAL[key]
    except KeyError:
        raise ValueError(f"unknown control direction {key!r}") from None


def gravity_from_params(params: Any) -> Callable[[int, float], float]:
    """The rig's forearm gravity load τ_grav,k(θ) as the subject's internal model sees it.

    ``params`` is a ``RigParams`` (SPEC §1.1): τ = m·g·r·cos(θ − θ_h), pulling
    towards negative θ. Read once here so the real-time path only does a cos.
    """
    amp = (
        float(params.gravity_torque_amplitude_nm(1)),
        float(params.gravity_torque_amplitude_nm(2)),
    )
    theta_h = float(params.horizontal_angle_rad)
    cos = math.cos

    def gravity(side: int, theta_rad: float) -> float:
        return amp[side - 1] * cos(theta_rad - theta_h)

    return gravity


def share_drive(
    mode: str,
    drive_nm: float,
    planned_omega_rad_s: float,
    assist_share: float,
    resist_torque_nm: float,
    resist_omega_scale_rad_s: float,
) -> tuple[float, float]:
    """Split the central drive into (active limb, helper limb) voluntary torques.

    Shared by the virtual and the interactive subject so both follow SPEC §4 the
    same way. In assisted mode the helper's torque has the sign of the active
    limb's; in resisted mode the helper opposes the planned motion and the active
    limb makes up for it, so the pair still delivers ``drive_nm``.
    """
    if mode == "active-assisted":
        helper = drive_nm * assist_share
        return drive_nm - helper, helper
    if mode == "active-resisted":
        helper = -resist_torque_nm * math.tanh(planned_omega_rad_s / resist_omega_scale_rad_s)
        return drive_nm - helper, helper
    # passive-driven: the healthy limb does everything, the other limb is limp.
    return drive_nm, 0.0


def _learned(initial: float, final: float, tasks_done: float, tau_tasks: float) -> float:
    """Saturating exponential from ``initial`` (no practice) to ``final``."""
    return final + (initial - final) * math.exp(-tasks_done / tau_tasks)


class SubjectConfig(BaseModel):
    """Parameters of the virtual subject. Torques are handle-side N·m, angles rad.

    Pairs named ``*_initial`` / ``*_final`` are the value before any practice and
    the asymptote after many tasks (see ``learning_tau_tasks``).
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    seed: int = Field(0, description="Seed of all of the subject's noise processes.")

    # --- inner loop (intrinsic impedance + short-latency reflexes, both limbs) ---
    drive_stiffness_nm_rad: float = Field(
        30.0,
        gt=0,
        description="Stiffness of the pair about the commanded trajectory "
        "(elbow intrinsic+reflex stiffness at low co-contraction is ~10–20 N·m/rad per arm).",
    )
    drive_damping_nm_s_rad: float = Field(
        4.0, ge=0, description="Damping of the pair about the commanded velocity."
    )
    ff_inertia_kg_m2: float = Field(
        0.24,
        ge=0,
        description="Internal model of the moved inertia (both terminals with "
        "rotor, handle and forearm: ≈ 2 × (1.2e-5·66² + 0.065)).",
    )
    ff_friction_nm: float = Field(
        1.0,
        ge=0,
        description="Internal model of the rig's friction felt at the active "
        "handle (two gearheads, 66·6.5 mN·m each, more when back-driven).",
    )
    ff_friction_unilateral_nm: float = Field(
        1.4,
        ge=0,
        description="Same, unilateral: the one limb also drives the free "
        "handle's gearhead through the loop, felt ×λ_T ≈ 1.6 ([LI] Eq. 3).",
    )
    friction_omega_scale_rad_s: float = Field(
        0.03,
        gt=0,
        description="Velocity scale of the smooth sign used for friction "
        "feedforward and resistance.",
    )

    # --- plan ---
    plan_smoothing_s: float = Field(
        0.15,
        gt=0,
        description="Time constant of the critically damped smoothing of "
        "the planned trajectory (corner rounding).",
    )
    anticipation_initial_s: float = Field(0.15, ge=0, le=1.0)
    anticipation_final_s: float = Field(
        0.30,
        ge=0,
        le=1.0,
        description="Lead on the visible reference; ≤ the 1 s "
        "look-ahead of the display. Roughly the smoothing lag (2τ) when well learned.",
    )
    aim_drift_initial_deg: float = Field(3.2, ge=0)
    aim_drift_final_deg: float = Field(
        2.0,
        ge=0,
        description="Std of the subject's aim around the (undrawn) centre line "
        "before the soft band bound (which reduces the effective std to ≈ 2.1° → 1.6°).",
    )
    aim_drift_tau_s: float = Field(1.5, gt=0, description="Correlation time of the aim drift.")
    aim_limit_band_fraction: float = Field(
        1.75,
        ge=0,
        description="Soft bound of the aim drift as a fraction of the band's "
        "half-width d/2 (the subject sees the band edges; 0 = unbounded).",
    )
    aim_drift_smoothing_s: float = Field(
        0.3, gt=0, description="Extra smoothing of the aim drift (no velocity spikes)."
    )

    # --- visual loop ---
    visual_delay_initial_s: float = Field(0.18, ge=0.0, le=0.5)
    visual_delay_final_s: float = Field(
        0.15, ge=0.0, le=0.5, description="Visual feedback delay (SPEC §9: 100–200 ms)."
    )
    visual_gain_initial: float = Field(0.35, ge=0)
    visual_gain_final: float = Field(
        0.55, ge=0, description="Proportional gain from the delayed seen error to θ_c."
    )
    visual_integral_initial_1_s: float = Field(1.0, ge=0)
    visual_integral_final_1_s: float = Field(
        1.6, ge=0, description="Integral gain (1/s) of the delayed seen error."
    )
    visual_error_limit_deg: float = Field(
        5.0, gt=0, description="Bound of the seen error the visual loop acts on."
    )
    visual_integral_limit_deg: float = Field(
        8.0, gt=0, description="Anti-windup bound of the visual correction."
    )

    # --- motor noise ---
    motor_noise_cv_initial: float = Field(0.06, ge=0)
    motor_noise_cv_final: float = Field(
        0.05, ge=0, description="Noise std per unit of |active command| (signal-dependent)."
    )
    motor_noise_floor_nm: float = Field(0.02, ge=0)
    motor_noise_bandwidth_hz: float = Field(
        4.0, gt=0, description="First-order bandwidth of the motor noise (force tremor)."
    )

    # --- friction feedforward (learning the rig) ---
    friction_ff_initial: float = Field(0.3, ge=0)
    friction_ff_final: float = Field(0.8, ge=0)

    learning_tau_tasks: float = Field(
        4.0, gt=0, description="Tasks for 63 % of the practice improvement."
    )
    tasks_done_initial: int = Field(0, ge=0, description="Practice before this session.")

    # --- impairment, recovered over sessions (our choice; for demos and tests) ---
    impairment_level: float = Field(
        0.0,
        ge=0,
        le=1,
        description="How impaired the tracking is before any session (0 = as configured "
        "above, 1 = the full excess below).",
    )
    impairment_aim_drift_deg: float = Field(
        2.5, ge=0, description="Extra aim-drift std at impairment 1, before any session."
    )
    impairment_noise_cv: float = Field(
        0.015, ge=0, description="Extra motor-noise cv at impairment 1, before any session."
    )
    impairment_floor: float = Field(
        0.15,
        ge=0,
        le=1,
        description="Fraction of the impairment excess that practice never removes.",
    )
    session_learning_tau: float = Field(
        1.0, gt=0, description="Sessions for 63 % of the recoverable impairment to go."
    )
    prior_sessions: int = Field(
        0, ge=0, description="Training sessions done before this one (practice across sessions)."
    )

    # --- gravity ---
    gravity_comp_gain: float = Field(
        0.9,
        ge=0,
        description="Fraction of the forearm's gravity torque an active limb "
        "compensates (imperfect internal model).",
    )
    limp_gravity_support: float = Field(
        1.0,
        ge=0,
        le=1,
        description="Fraction of a limp limb's weight carried by an arm "
        "support (1 = fully supported, as when a therapist rests it on the table).",
    )

    centre_integral_1_s: float = Field(
        1.5,
        ge=0,
        description="Integral gain (1/s) with which the subject closes the gap "
        "between the two handles it holds (matters when the loop is open).",
    )
    centre_integral_limit_deg: float = Field(5.0, gt=0)
    centre_gap_limit_deg: float = Field(
        3.0, gt=0, description="Gap beyond which the centring effort stops growing."
    )
    positioning_speed_rad_s: float = Field(
        math.radians(15.0),
        gt=0,
        description="Speed at which the held posture moves to a "
        "new angle between tasks (hold_posture) and a task's start offset is removed.",
    )

    # --- hand-over from another driver (the browser's "I'll drive", SPEC §9) ---
    handover_accel_rad_s2: float = Field(
        math.radians(150.0),
        gt=0,
        description="Acceleration bound of the commanded "
        "trajectory while it blends from the hand-over state onto the subject's own, "
        "well under the 500 °/s² safety trip.",
    )
    handover_time_constant_s: float = Field(
        0.5,
        gt=0,
        description="Time constant of that blend, and of the decay of the drive "
        "torque the previous driver was giving (bumpless transfer).",
    )

    # --- force sharing ---
    assist_share: float = Field(
        0.5,
        ge=0,
        lt=1,
        description="Fraction of the drive the helper limb gives in active-assisted mode.",
    )
    resist_torque_nm: float = Field(
        0.6,
        ge=0,
        description="Helper's resistance in active-resisted mode ([LI] §4.2.2: "
        "'a relatively small resistant force').",
    )
    helper_on_free_handle: bool = Field(
        False,
        description="Unilateral pattern: a second person loads the free handle per "
        "mode ([LI] §4.3); otherwise the free handle gets zero limb torque.",
    )
    limp_stiffness_nm_rad: float = Field(
        0.5,
        ge=0,
        description="Passive tone of a limp limb about its rest posture "
        "(relaxed elbow: ~0.5–2 N·m/rad; the slave motor must carry it, ≤ 2.8 N·m).",
    )
    limp_damping_nm_s_rad: float = Field(0.15, ge=0)
    rest_posture_rad: float | None = Field(
        None,
        description="Rest posture of a limp limb; None = the middle of the task's "
        "reference range (a limp forearm settles mid-range on its support).",
    )

    # --- caps and impairment ---
    torque_cap_nm: float = Field(
        6.0, gt=0, description="Maximum active handle torque of a healthy limb."
    )
    impaired_side: Literal["left", "right"] | None = Field(
        None,
        description="Side of the impaired limb (left = terminal 1). Per SPEC §4 it "
        "should be the active limb in active-assisted/-resisted and the limp one in "
        "passive-driven; the model does not enforce it, so any pairing can be simulated.",
    )
    weakness_cap_scale: float = Field(
        1.0, gt=0, le=1, description="Impaired limb's torque cap = scale × torque_cap_nm."
    )
    spasticity_gain_nm_s_rad: float = Field(
        0.0,
        ge=0,
        description="Velocity-dependent resistance of the impaired limb above "
        "the threshold (0 = no spasticity).",
    )
    spasticity_threshold_rad_s: float = Field(
        0.35, ge=0, description="Stretch-velocity threshold of spasticity (≈ 20 °/s)."
    )
    spasticity_cap_nm: float = Field(2.0, ge=0, description="Bound of the spastic torque.")

    @model_validator(mode="after")
    def _check(self) -> SubjectConfig:
        if self.impaired_side is None and (
            self.weakness_cap_scale != 1.0 or self.spasticity_gain_nm_s_rad != 0.0
        ):
            raise ValueError("weakness/spasticity need impaired_side")
        return self


@dataclass(frozen=True, slots=True)
class LearnedParams:
    """Practice-dependent parameters in force for one task."""

    tasks_done: int
    visual_delay_s: float
    visual_gain: float
    visual_integral_1_s: float
    aim_drift_rad: float
    motor_noise_cv: float
    friction_ff: float
    anticipation_s: float


@dataclass(slots=True)
class TorqueBreakdown:
    """Components of the last tick's torques, for tests and diagnostics (N·m)."""

    drive_nm: float = 0.0
    voluntary_1_nm: float = 0.0  # share of the drive given by the limb on terminal 1
    voluntary_2_nm: float = 0.0
    passive_1_nm: float = 0.0  # limp tone + spasticity (not capped by the torque cap)
    passive_2_nm: float = 0.0
    theta_c_rad: float = 0.0


@dataclass(frozen=True, slots=True)
class _Roles:
    """Who does what on which handle (computed when mode/pattern change)."""

    mode: str
    active: int  # terminal of the limb providing the active force
    assist_share: float  # helper's share of the drive when mode is active-assisted
    on_1: bool  # a limb (or a helper person) holds handle 1
    on_2: bool
    limp_1: bool
    limp_2: bool
    own_1: bool  # the subject's own forearm (its weight is in the rig physics)
    own_2: bool
    centre: bool  # both handles held actively: differential centring applies
    weight_1: float  # weight of handle 1 in the angle the drive acts on

    @classmethod
    def positioning(cls, active: int) -> _Roles:
        """Between tasks and while aligning at the start angle: both handles are held
        actively and brought together (in passive-driven or unilateral work the
        therapist places the limp or free handle, as on the real rig)."""
        return cls("active-assisted", active, 0.5, True, True, False, False, True, True, True, 0.5)

    @classmethod
    def for_task(
        cls, mode: str, pattern: str, active: int, helper_on_free: bool, assist_share: float
    ) -> _Roles:
        unilateral = pattern == "unilateral"
        helper_on = not unilateral or (helper_on_free and mode != "passive-driven")
        helper_limp = mode == "passive-driven" and not unilateral
        # A second person on the free handle is not the subject's own limb.
        helper_own = not unilateral
        centre = helper_on and not helper_limp
        # The drive acts on the handles the subject moves actively.
        w_active = 0.5 if centre else 1.0
        w1 = w_active if active == 1 else 1.0 - w_active
        if active == 1:
            return cls(
                mode,
                1,
                assist_share,
                True,
                helper_on,
                False,
                helper_limp,
                True,
                helper_own,
                centre,
                w1,
            )
        return cls(
            mode, 2, assist_share, helper_on, True, helper_limp, False, helper_own, True, centre, w1
        )


class LimbPair:
    """The two limbs' bodies: force sharing, gravity, noise, caps, impairment.

    Shared by :class:`VirtualSubject` and the interactive source so both obey
    SPEC §4 identically; subclasses compute the central drive.
    """

    def __init__(
        self,
        config: SubjectConfig | None = None,
        *,
        dt_s: float = 1e-3,
        gravity_torque: Callable[[int, float], float] | None = None,
    ) -> None:
        """``gravity_torque(side, theta_rad) -> N·m`` is the rig's forearm gravity load
        (the term the physics subtracts; see :func:`gravity_from_params`), or None
        when the physics has none."""
        self.config = config or SubjectConfig()
        self.dt_s = dt_s
        self._gravity = gravity_torque
        self.breakdown = TorqueBreakdown()
        # Before any task both limbs hold together; afterwards the last task's roles
        # stay (a limp limb stays limp between passive-driven tasks).
        self._mode = "active-assisted"
        self._active = 1
        self._pattern = "bimanual"
        self._rest = 0.0
        self._noise_cv = 0.0
        self._positioning = True
        self._roles = _Roles.positioning(self._active)
        self._xd = 0.0  # integral of the handles' gap (differential centring)
        # Bumpless transfer between drivers: the previous driver's drive torque
        # minus ours, decaying (see _take_drive).
        self._drive_off = 0.0
        self._drive_decay = math.exp(-dt_s / self.config.handover_time_constant_s)
        self._centre_limit = math.radians(self.config.centre_integral_limit_deg)
        self._centre_gap_limit = math.radians(self.config.centre_gap_limit_deg)

    def _set_roles(self, mode: object, direction: object, pattern: object) -> None:
        mode_s, pattern_s = mode_value(mode), mode_value(pattern)
        if mode_s not in _MODES:
            raise ValueError(f"unknown mode {mode_s!r}")
        if pattern_s not in _PATTERNS:
            raise ValueError(f"unknown pattern {pattern_s!r}")
        active = active_terminal(direction)
        self._mode, self._pattern, self._active = mode_s, pattern_s, active
        self._update_roles()

    def _set_positioning(self, positioning: bool) -> None:
        self._positioning = positioning
        self._update_roles()

    def _update_roles(self) -> None:
        """Precompute who holds which handle, so the tick path only reads a table."""
        if self._positioning:
            self._roles = _Roles.positioning(self._active)
        else:
            self._roles = _Roles.for_task(
                self._mode,
                self._pattern,
                self._active,
                self.config.helper_on_free_handle,
                self.config.assist_share,
            )

    def _take_drive(self, previous_nm: float | None, drive_nm: float) -> None:
        """Taking over from a driver that gave ``previous_nm`` (None: not known):
        start from its drive torque rather than step to ours (a torque step is an
        acceleration step for the safety supervisor)."""
        self._drive_off = 0.0 if previous_nm is None else previous_nm - drive_nm

    def _carry_drive(self, drive_nm: float) -> float:
        """``drive_nm`` plus the decaying hand-over offset (real-time path)."""
        off = self._drive_off
        decayed = off * self._drive_decay
        self._drive_off = decayed if (decayed if decayed > 0.0 else -decayed) > 1e-6 else 0.0
        return drive_nm + off

    def _seen(self, th1: float, w1: float, th2: float, w2: float) -> tuple[float, float]:
        """Angle and rate the drive acts on: the mean of the handles the subject moves."""
        a = self._roles.weight_1
        b = 1.0 - a
        return a * th1 + b * th2, a * w1 + b * w2

    def _distribute(
        self,
        drive: float,
        omega_c: float,
        th1: float,
        w1: float,
        th2: float,
        w2: float,
        noise_active: float,
        noise_helper: float,
    ) -> tuple[float, float]:
        """Force sharing, gravity, noise, caps and impairment for both limbs.

        Noise samples are given per *role* (active limb, helper limb) so that
        swapping the control direction mirrors the torques exactly.
        """
        c = self.config
        r = self._roles
        if r.mode == "active-assisted":
            v_help = drive * r.assist_share
            v_act = drive - v_help
        else:
            v_act, v_help = share_drive(
                r.mode,
                drive,
                omega_c,
                c.assist_share,
                c.resist_torque_nm,
                c.friction_omega_scale_rad_s,
            )
        if r.active == 1:
            v1, v2 = v_act, v_help
            n1, n2 = noise_active, noise_helper
        else:
            v1, v2 = v_help, v_act
            n1, n2 = noise_helper, noise_active
        if r.centre:
            # Each arm also holds its own handle: a differential stiffness about the
            # pair's mean. It sums to zero (the drive is untouched) and vanishes
            # while the loop mirrors the handles; with the loop open (between tasks,
            # after a fault) it brings the two handles together, as a subject does.
            # Seeing both handles, the subject also integrates their gap away, so
            # friction cannot leave them stuck a few degrees apart.
            k = 0.5 * c.drive_stiffness_nm_rad
            b = 0.5 * c.drive_damping_nm_s_rad
            gap = th2 - th1
            lim = self._centre_limit
            xd = self._xd + c.centre_integral_1_s * gap * self.dt_s
            xd = lim if xd > lim else (-lim if xd < -lim else xd)
            self._xd = xd
            # A large gap is closed at a bounded effort, not with a torque step.
            g = gap + xd
            glim = self._centre_gap_limit
            g = glim if g > glim else (-glim if g < -glim else g)
            d = 0.5 * (k * g + b * (w2 - w1))
            v1 += d
            v2 -= d
        noise_cv = self._noise_cv
        tau1, p1 = self._limb(1, r.on_1, r.own_1, r.limp_1, v1, th1, w1, n1, noise_cv)
        tau2, p2 = self._limb(2, r.on_2, r.own_2, r.limp_2, v2, th2, w2, n2, noise_cv)
        bd = self.breakdown
        bd.drive_nm = drive
        bd.voluntary_1_nm = v1 if r.on_1 and not r.limp_1 else 0.0
        bd.voluntary_2_nm = v2 if r.on_2 and not r.limp_2 else 0.0
        bd.passive_1_nm = p1
        bd.passive_2_nm = p2
        return tau1, tau2

    def _limb(
        self,
        side: int,
        on_handle: bool,
        own_limb: bool,
        limp: bool,
        voluntary: float,
        theta: float,
        omega: float,
        noise: float,
        noise_cv: float,
    ) -> tuple[float, float]:
        """One limb's handle torque and its passive part."""
        if not on_handle:
            return 0.0, 0.0
        c = self.config
        impaired = (c.impaired_side == "left" and side == 1) or (
            c.impaired_side == "right" and side == 2
        )
        grav = 0.0
        if self._gravity is not None and own_limb:
            g = self._gravity(side, theta)
            grav = (c.limp_gravity_support if limp else c.gravity_comp_gain) * g
        passive = 0.0
        if limp:
            # Limp limb: passive tone about the rest posture; the arm support's
            # share of gravity is not muscle torque, so it is not noisy or capped.
            passive = -c.limp_stiffness_nm_rad * (theta - self._rest) - (
                c.limp_damping_nm_s_rad * omega
            )
            active = 0.0
            support = grav
        else:
            command = voluntary + grav
            sigma = noise_cv * (command if command >= 0.0 else -command) + c.motor_noise_floor_nm
            active = command + sigma * noise
            support = 0.0
        cap = c.torque_cap_nm * (c.weakness_cap_scale if impaired else 1.0)
        if active > cap:
            active = cap
        elif active < -cap:
            active = -cap
        if impaired and c.spasticity_gain_nm_s_rad > 0.0:
            excess = (omega if omega >= 0.0 else -omega) - c.spasticity_threshold_rad_s
            if excess > 0.0:
                spas = c.spasticity_gain_nm_s_rad * excess
                if spas > c.spasticity_cap_nm:
                    spas = c.spasticity_cap_nm
                passive -= spas if omega > 0.0 else -spas
        return active + support + passive, passive


#: A hand-over state: (θ rad, ω rad/s, central drive N·m); None = not known.
_Rebase = tuple[float | None, float | None, float | None]


class VirtualSubject(LimbPair):
    """Simulated human on both handles; implements ``LimbTorqueSource``.

    Typical use: ``set_task(reference, mode, direction, pattern)`` before a task,
    let the rig call :meth:`torques` every tick, ``end_task()`` afterwards (which
    counts the practice). Between tasks the subject holds its posture.
    """

    def __init__(
        self,
        config: SubjectConfig | None = None,
        *,
        dt_s: float = 1e-3,
        gravity_torque: Callable[[int, float], float] | None = None,
    ) -> None:
        super().__init__(config, dt_s=dt_s, gravity_torque=gravity_torque)
        self.tasks_done = self.config.tasks_done_initial
        self._task_index = 0  # tasks started, for per-task seeds
        self._has_task = False
        self._t0: float | None = None
        self._hold: float | None = None  # commanded hold angle between tasks
        self._hold_target: float | None = None  # where hold_posture asked to go
        self._x_hold = 0.0  # integral action of the hold (friction, gravity residual)
        self._n = 0
        self._ref: list[float] = []
        self._plan_th: list[float] = []
        self._plan_w: list[float] = []
        self._ff: list[float] = []
        self._drift: list[float] = []
        self._noise_act: list[float] = []
        self._noise_help: list[float] = []
        self._delay_ticks = 0
        self._ring: list[float] = [0.0]
        self._ring_ref: list[float] = [0.0]
        self._x = 0.0
        self._x0 = 0.0  # start offset, removed at positioning speed
        self._e_v = 0.0
        self._e_limit = math.radians(self.config.visual_error_limit_deg)
        self._theta_c = 0.0
        self._last_tick = -1
        # Hand-over from another driver (rebase): published by one attribute
        # assignment, taken by the tick thread; then the commanded trajectory
        # carries a decaying offset (position, velocity) and drive torque.
        self._pending_rebase: _Rebase | None = None
        self._blending = False
        self._blend_e = 0.0
        self._blend_w = 0.0
        self.learned = self.learned_params()
        self._noise_cv = self.learned.motor_noise_cv

    # --- learning ------------------------------------------------------------
    def impairment_excess(self) -> float:
        """Share of the impairment excess left this session: level × (floor + (1 − floor)
        · exp(−prior_sessions / τ_sessions)); 0 for an unimpaired subject."""
        c = self.config
        recoverable = (1.0 - c.impairment_floor) * math.exp(
            -c.prior_sessions / c.session_learning_tau
        )
        return c.impairment_level * (c.impairment_floor + recoverable)

    def learned_params(self, tasks_done: int | None = None) -> LearnedParams:
        """Parameters after ``tasks_done`` tasks (default: the current count), with the
        impairment excess left after ``prior_sessions`` sessions."""
        c = self.config
        n = self.tasks_done if tasks_done is None else tasks_done
        tau = c.learning_tau_tasks
        excess = self.impairment_excess()
        return LearnedParams(
            tasks_done=n,
            visual_delay_s=_learned(c.visual_delay_initial_s, c.visual_delay_final_s, n, tau),
            visual_gain=_learned(c.visual_gain_initial, c.visual_gain_final, n, tau),
            visual_integral_1_s=_learned(
                c.visual_integral_initial_1_s, c.visual_integral_final_1_s, n, tau
            ),
            aim_drift_rad=math.radians(
                _learned(c.aim_drift_initial_deg, c.aim_drift_final_deg, n, tau)
                + excess * c.impairment_aim_drift_deg
            ),
            motor_noise_cv=_learned(c.motor_noise_cv_initial, c.motor_noise_cv_final, n, tau)
            + excess * c.impairment_noise_cv,
            friction_ff=_learned(c.friction_ff_initial, c.friction_ff_final, n, tau),
            anticipation_s=_learned(c.anticipation_initial_s, c.anticipation_final_s, n, tau),
        )

    # --- task lifecycle --------------------------------------------------------
    def set_task(
        self,
        reference: ReferenceLike,
        mode: object = "active-assisted",
        direction: object = "left-to-right",
        pattern: object = "bimanual",
        *,
        t_start_s: float | None = None,
    ) -> None:
        """Prepare a task: precompute plan, drift and noise (not real-time code).

        ``t_start_s`` is the simulated time of the reference's t = 0; None means
        the first :meth:`torques` call after this one.
        """
        self._set_roles(mode, direction, pattern)
        c, dt = self.config, self.dt_s
        self.learned = lp = self.learned_params()
        self._noise_cv = lp.motor_noise_cv

        ref = np.asarray(reference.theta_ref_rad, dtype=float)
        n = int(ref.size)
        if n < 2:
            raise ValueError("reference needs at least two samples")
        # A reference that does not move is a "bring the handles to the start"
        # hold: both handles are positioned actively whatever the mode.
        self._set_positioning(bool(np.ptp(ref) == 0.0))
        rng = np.random.default_rng([c.seed, self._task_index])
        self._task_index += 1

        # Plan: visible reference shifted forward by the anticipation lead, then a
        # critically damped 2nd-order smoothing (two cascaded first-order lags).
        lead = round(lp.anticipation_s / dt)
        shifted = np.concatenate([ref[lead:], np.full(min(lead, n), ref[-1])])[:n]
        a = dt / (c.plan_smoothing_s + dt)
        plan = _lowpass(_lowpass(shifted, a, ref[0]), a, ref[0])
        plan_w = np.gradient(plan, dt)
        plan_acc = np.gradient(plan_w, dt)
        friction = (
            c.ff_friction_unilateral_nm if self._pattern == "unilateral" else (c.ff_friction_nm)
        )
        ff = c.ff_inertia_kg_m2 * plan_acc + lp.friction_ff * friction * np.tanh(
            plan_w / c.friction_omega_scale_rad_s
        )

        # Aim drift: Ornstein–Uhlenbeck with the learned std, starting at rest.
        phi = math.exp(-dt / c.aim_drift_tau_s)
        # Smoothed once more so the aim wanders without velocity spikes; rescaled so
        # its std stays the configured one.
        drift = _ar1(rng.standard_normal(n), phi, lp.aim_drift_rad)
        b = dt / (c.aim_drift_smoothing_s + dt)
        gain = math.sqrt((1.0 + phi * (1.0 - b)) / (1.0 - phi * (1.0 - b)) * b / (2.0 - b))
        drift = _lowpass(drift, b, 0.0) / gain
        # The subject sees the band's edges: the aim wanders inside it, softly
        # bounded (tanh) at a fraction of the half-width, never far outside it.
        band = getattr(reference, "band_width_rad", None)
        if band is not None and c.aim_limit_band_fraction > 0.0:
            h = 0.5 * float(band) * c.aim_limit_band_fraction
            drift = h * np.tanh(drift / h)
        if self._positioning:
            drift[:] = 0.0  # a start marker is not a band: the aim is on it
        # Unit-variance band-limited motor noise per limb (by role).
        phi_n = math.exp(-2.0 * math.pi * c.motor_noise_bandwidth_hz * dt)
        noise_act = _ar1(rng.standard_normal(n), phi_n, 1.0, stationary_start=True)
        noise_help = _ar1(rng.standard_normal(n), phi_n, 1.0, stationary_start=True)

        self._n = n
        self._ref = ref.tolist()
        self._plan_th = plan.tolist()
        self._plan_w = plan_w.tolist()
        self._ff = ff.tolist()
        self._drift = drift.tolist()
        self._noise_act = noise_act.tolist()
        self._noise_help = noise_help.tolist()
        self._e_limit = math.radians(c.visual_error_limit_deg)
        self._delay_ticks = max(0, round(lp.visual_delay_s / dt))
        size = self._delay_ticks + 1
        self._ring = [float("nan")] * size
        self._ring_ref = [float("nan")] * size
        self._x = 0.0
        self._x0 = 0.0
        self._e_v = 0.0
        self._last_tick = -1
        mid = 0.5 * (float(ref.min()) + float(ref.max()))
        self._rest = mid if c.rest_posture_rad is None else c.rest_posture_rad
        self._t0 = t_start_s
        self._has_task = True

    def hold_posture(self, angle_rad: float) -> None:
        """Between tasks: hold both limbs at ``angle_rad`` (e.g. a task's start angle).

        The next task starts bumplessly from there (added for the protocol
        runner's alignment step).
        """
        if self._has_task:
            self.end_task()
        # The commanded angle slews there (positioning_speed_rad_s) rather than
        # jumping: a step would fling free handles past the acceleration limit.
        self._hold_target = float(angle_rad)

    def end_task(self) -> None:
        """Finish the task: count it as practice and hold the current posture.

        A positioning hold (a reference that does not move) is not practice.
        """
        if self._has_task and not self._positioning:
            self.tasks_done += 1
        # Hold the last commanded posture, so ending a task is bumpless too.
        self._hold = self._theta_c if self._has_task and self._last_tick >= 0 else None
        self._hold_target = None
        self._x_hold = 0.0
        self._has_task = False
        self._set_positioning(True)
        self.learned = self.learned_params()
        self._noise_cv = self.learned.motor_noise_cv

    def rebase(
        self,
        theta_rad: float | None = None,
        omega_rad_s: float | None = None,
        drive_nm: float | None = None,
    ) -> None:
        """Take the limb over from another driver (the browser) without a bump.

        From the next tick the commanded trajectory starts at ``theta_rad`` /
        ``omega_rad_s`` (None: where the handles are and how fast they move) and
        blends onto the subject's own — the task's plan, or the held posture,
        which becomes where the limb comes to rest — at bounded acceleration
        (``handover_accel_rad_s2``); the previous driver's central drive
        ``drive_nm`` (None: not known) is where the drive torque starts, the
        difference decaying over ``handover_time_constant_s``. Jumping straight to the subject's
        own trajectory tripped the acceleration limit (issue 12). Any thread.
        """
        values: _Rebase = (theta_rad, omega_rad_s, drive_nm)
        if not all(v is None or math.isfinite(v) for v in values):
            raise ValueError("rebase state must be finite")
        self._pending_rebase = values

    def note_time(self, t_s: float) -> None:
        """Another driver holds the limb at ``t_s``: keep the task's clock running.

        A task's t = 0 is the subject's first tick after ``set_task``; while the
        browser drives, that tick is this call (cheap: real-time thread).
        """
        if self._has_task and self._t0 is None:
            self._t0 = t_s

    # --- real-time path ----------------------------------------------------------
    def torques(self, t_s: float, state: HandleState) -> tuple[float, float]:
        """Handle-side limb torques (τ_limb,1, τ_limb,2) in N·m for this tick."""
        c = self.config
        th1 = state.theta_1_rad
        w1 = state.omega_1_rad_s
        th2 = state.theta_2_rad
        w2 = state.omega_2_rad_s
        seen, seen_w = self._seen(th1, w1, th2, w2)
        rebase = self._pending_rebase
        if rebase is not None:
            self._pending_rebase = None
            th0 = seen if rebase[0] is None else rebase[0]
            w0 = seen_w if rebase[1] is None else rebase[1]

        if self._has_task:
            if self._t0 is None:
                self._t0 = t_s
            if rebase is not None:
                # What vision remembers is from before the other driver took over,
                # and the task's start offset is the blend's job now.
                ring_size = len(self._ring)
                self._ring = [float("nan")] * ring_size
                self._ring_ref = [float("nan")] * ring_size
                self._e_v = 0.0
                self._x0 = 0.0
                if self._last_tick < 0:
                    self._x = 0.0
            elif self._last_tick < 0:
                # Bumpless start: the commanded posture begins where the subject
                # was holding (or is), and vision then pulls it onto the plan.
                start = self._theta_c if self._hold is not None else seen
                self._x0 = start - self._plan_th[0] - self._drift[0]
                self._x = 0.0
            i = round((t_s - self._t0) / self.dt_s)
            if i < 0:
                i = 0
            last = self._n - 1
            k = i if i < last else last
            if rebase is not None:
                self._start_blend(
                    th0 - (self._plan_th[k] + self._drift[k] + self._x), w0 - self._plan_w[k]
                )
            # Delayed visual error: the ring holds what was on screen D ticks ago.
            # Only advance once per tick so repeated calls (diagnostics) are harmless.
            ring = self._ring
            size = len(ring)
            slot = i % size
            if i != self._last_tick:
                # The start offset is removed by a deliberate movement at a bounded
                # speed; the subject expects it, so vision does not fight it.
                x0 = self._x0
                if x0 != 0.0:
                    step = c.positioning_speed_rad_s * self.dt_s
                    x0 = x0 - step if x0 > step else (x0 + step if x0 < -step else 0.0)
                    self._x0 = x0
                if self._blending:
                    self._blend_step(True)
                    x0 += self._blend_e  # the subject expects its own blend too
                old_seen = ring[slot]
                old_ref = self._ring_ref[slot]
                ring[slot] = seen
                # The subject compares the handle with where it *thinks* the
                # centre is, so the aim drift is not corrected by vision.
                self._ring_ref[slot] = self._ref[k] + self._drift[k] + x0
                e_v = 0.0 if old_seen != old_seen else old_ref - old_seen  # NaN: not yet seen
                # A subject answers a large error with a controlled movement, not
                # a proportional jump (and a positioning hold may start far off).
                elim = self._e_limit
                e_v = elim if e_v > elim else (-elim if e_v < -elim else e_v)
                lim = math.radians(c.visual_integral_limit_deg)
                x = self._x + self.learned.visual_integral_1_s * e_v * self.dt_s
                self._x = lim if x > lim else (-lim if x < -lim else x)
                self._e_v = e_v
                self._last_tick = i
            e_v = self._e_v
            theta_c = (
                self._plan_th[k]
                + self._drift[k]
                + self._x0
                + self._x
                + self.learned.visual_gain * e_v
            )
            omega_c = self._plan_w[k]
            if self._blending:
                theta_c += self._blend_e
                omega_c += self._blend_w
            self._theta_c = theta_c
            ff = self._ff[k]
            n1 = self._noise_act[k]
            n2 = self._noise_help[k]
        else:
            hold = self._hold
            if hold is None:
                hold = seen
            if rebase is not None:
                # The held posture is where the other driver left the limb; its
                # motion is stopped at bounded deceleration, not at once.
                hold = th0
                self._x_hold = 0.0
                self._start_blend(0.0, w0)
            omega_c = 0.0
            if self._blending:
                self._blend_step(False)
                hold += self._blend_w * self.dt_s
                omega_c = self._blend_w
            target = self._hold_target
            if target is not None and target != hold:
                step = c.positioning_speed_rad_s * self.dt_s
                if target > hold + step:
                    hold += step
                    omega_c += c.positioning_speed_rad_s
                elif target < hold - step:
                    hold -= step
                    omega_c -= c.positioning_speed_rad_s
                else:
                    hold = target
            self._hold = hold
            # Integral action (what vision does during a task), so friction and
            # the gravity residual cannot leave the handles short of the target.
            lim = math.radians(c.visual_integral_limit_deg)
            xh = self._x_hold + self.learned.visual_integral_1_s * (hold - seen) * self.dt_s
            self._x_hold = xh = lim if xh > lim else (-lim if xh < -lim else xh)
            theta_c = hold + xh
            self._theta_c = theta_c
            ff = 0.0
            n1 = n2 = 0.0

        drive = (
            c.drive_stiffness_nm_rad * (theta_c - seen)
            + c.drive_damping_nm_s_rad * (omega_c - seen_w)
            + ff
        )
        if rebase is not None:
            self._take_drive(rebase[2], drive)
        if self._drive_off != 0.0:
            drive = self._carry_drive(drive)
        self.breakdown.theta_c_rad = theta_c
        return self._distribute(drive, omega_c, th1, w1, th2, w2, n1, n2)

    def _start_blend(self, e_rad: float, w_rad_s: float) -> None:
        self._blend_e, self._blend_w = e_rad, w_rad_s
        self._blending = True

    def _blend_step(self, to_zero: bool) -> None:
        """Advance the hand-over offset one tick: towards zero at ≤ positioning speed
        (or, ``to_zero`` False, only its velocity to zero) at bounded acceleration."""
        c = self.config
        dt = self.dt_s
        e, w = self._blend_e, self._blend_w
        if to_zero:
            vmax = c.positioning_speed_rad_s
            want = -e / c.handover_time_constant_s
            want = vmax if want > vmax else (-vmax if want < -vmax else want)
        else:
            want = 0.0
        dv = c.handover_accel_rad_s2 * dt
        w = w + dv if want > w + dv else (w - dv if want < w - dv else want)
        e = e + w * dt if to_zero else 0.0
        if (e if e > 0.0 else -e) < 1e-5 and (w if w > 0.0 else -w) < 1e-4:
            e = w = 0.0
            self._blending = False
        self._blend_e, self._blend_w = e, w


def _lowpass(x: np.ndarray, a: float, x0: float) -> np.ndarray:
    """First-order low-pass y[i] = y[i-1] + a·(x[i] − y[i-1]), y[-1] = x0."""
    from scipy.signal import lfilter

    y, _ = lfilter([a], [1.0, a - 1.0], x, zi=[(1.0 - a) * x0])
    return np.asarray(y, dtype=float)


def _ar1(
    white: np.ndarray, phi: float, std: float, *, stationary_start: bool = False
) -> np.ndarray:
    """AR(1) process with stationary std ``std`` (starting at 0 unless stationary)."""
    from scipy.signal import lfilter

    gain = std * math.sqrt(1.0 - phi * phi)
    zi = [phi * std * float(white[0])] if stationary_start else [0.0]
    y, _ = lfilter([gain], [1.0, -phi], white, zi=zi)
    return np.asarray(y, dtype=float)
