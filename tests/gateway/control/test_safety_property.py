"""Property: whatever the limbs do, the rig never carries a terminal > 2° past its limit.

The limb on terminal 1 applies a random piecewise torque profile (the master,
pushed by the subject); terminal 2 carries a passive forearm (inertia, no
gravity) and a random viscous load, so any motion of terminal 2 is produced by
the rig. After the profile the limbs let go and everything coasts to rest. The
property is checked on terminal 2, the terminal the rig carries: terminal 1 is
moved by the subject's own limb, which the rig cannot (and after a trip does
not) stop — the paper's design: the handles go free ([LI] §3.3.1).
"""

from __future__ import annotations

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gateway.control.safety import SafetyLimits
from gateway.engine import DriveMode, TickEngine
from gateway.rig.sim.params import RigParams
from gateway.rig.sim.physics import PhysicsState
from gateway.rig.sim.rig import SimRig

LO_DEG, HI_DEG = -20.0, 30.0
segment = st.tuples(
    st.integers(50, 600),  # ramp duration to the next level, ticks
    st.floats(-3.0, 3.0),  # torque level on handle 1, N·m
)


class Profile:
    """Torque on handle 1 ramps linearly between the segment levels (smooth, so
    the acceleration limit does not always trip first), then 0."""

    def __init__(self, segments: list[tuple[int, float]], load: float) -> None:
        self.knots: list[tuple[float, float]] = [(0.0, 0.0)]
        t = 0.0
        for n, tq in segments:
            t += n * 1e-3
            self.knots.append((t, tq))
        self.load = load

    def torques(self, t_s: float, state: PhysicsState) -> tuple[float, float]:
        tau_1 = 0.0  # after the profile the subject lets go
        knots = self.knots
        for k in range(1, len(knots)):
            t1, q1 = knots[k]
            if t_s < t1:
                t0, q0 = knots[k - 1]
                tau_1 = q0 + (q1 - q0) * (t_s - t0) / (t1 - t0)
                break
        return tau_1, -self.load * state.omega_2_rad_s


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    segments=st.lists(segment, min_size=1, max_size=5),
    load=st.floats(0.0, 1.0),
    start_deg=st.floats(LO_DEG + 1.0, HI_DEG - 1.0),
)
def test_random_limb_torques_never_carry_terminal_2_past_its_limit(
    segments: list[tuple[int, float]], load: float, start_deg: float
) -> None:
    params = RigParams(limb_mass_kg_1=0.0, limb_mass_kg_2=0.0)  # forearm inertia, no gravity
    rig = SimRig(params, limb_source=Profile(segments, load))
    start = math.radians(start_deg)
    rig.physics.set_state(PhysicsState(0.0, start, 0.0, start, 0.0))
    eng = TickEngine(
        rig, drive_mode=DriveMode.ASSISTED, limits=SafetyLimits.from_rom_deg(LO_DEG, HI_DEG)
    )
    eng.open()
    worst = 0.0
    total = sum(n for n, _ in segments) + 2000  # then 2 s to coast to rest
    for _ in range(total):
        eng.tick()
        th2 = math.degrees(rig.physics.state.theta_2_rad)
        worst = max(worst, th2 - HI_DEG, LO_DEG - th2)
    assert worst <= 2.0, f"terminal 2 went {worst:.2f}° past its limit ({eng.fault})"
