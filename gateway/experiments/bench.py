"""Bench harness for the validation experiments of SPEC §1.2 ([LI] §3.3.4).

The paper's bench: a DC driving motor turns the master terminal at a reference
velocity, a load (weight or an operator's hand) resists at the slave terminal,
torque transducers sit at both handle bases, dSPACE runs the tracking
controller at 1 kHz. Here: :class:`SimRig` without forearms, a velocity-servo
driving motor and a scripted load (:class:`Bench`, a ``LimbTorqueSource``),
the control engineer's :class:`CountsEstimator` and
:class:`MasterSlaveController` closing the loop through the encoder counts —
the same per-tick chain the gateway runs (read → estimate → control → write).

The safety supervisor is deliberately not in the loop: these runs measure the
physics and the controller; trips are the subject of the ``safety`` experiment.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from gateway.control.controller import ControllerGains, ControllerOptions, MasterSlaveController
from gateway.control.estimator import CountsEstimator
from gateway.rig.base import Command
from gateway.rig.sim.params import RigParams
from gateway.rig.sim.physics import PhysicsState
from gateway.rig.sim.rig import SimRig

__all__ = ["Assist", "Bench", "BenchRecord", "bench_params", "moving_average", "ramp", "run_bench"]

Profile = Callable[[float], float]


class Assist(enum.Enum):
    """How the loop is closed."""

    CONTROLLER = "controller"  # bridge enabled, α from the tracking controller
    DIRECT = "direct"  # motors connected directly: bridge enabled at α = 0 (no e_sup)


def bench_params(n_master: float = 66.0, n_slave: float = 66.0, **changes: object) -> RigParams:
    """The [LI] §3.3.4 bench: no forearms, master on side 1, torque transducers fitted."""
    base = RigParams(torque_channels=True)
    return base.without_limbs(gear_ratio_1=n_master, gear_ratio_2=n_slave, **changes)


class Bench:
    """Driving motor on terminal 1 (velocity servo) and a resistant load on terminal 2.

    The driving motor has its own speed loop (the bench motor's driver): a PI
    on the true terminal-1 velocity, or, with ``omega_ref=None``, a plain torque
    profile ``drive_torque``. ``load`` is the resistant torque (N·m, positive
    opposing positive motion) applied to terminal 2.
    """

    def __init__(
        self,
        *,
        omega_ref: Profile | None = None,
        drive_torque: Profile | None = None,
        load: Profile | None = None,
        kp_nm_s_rad: float = 20.0,
        ki_nm_rad: float = 400.0,
        dt_s: float = 1e-3,
    ) -> None:
        self.omega_ref = omega_ref
        self.drive_torque = drive_torque
        self.load = load
        self.kp = kp_nm_s_rad
        self.ki = ki_nm_rad
        self.dt = dt_s
        self._integral = 0.0

    def torques(self, t_s: float, state: PhysicsState) -> tuple[float, float]:
        if self.omega_ref is not None:
            err = self.omega_ref(t_s) - state.omega_1_rad_s
            self._integral += err * self.dt
            tau_1 = self.kp * err + self.ki * self._integral
        else:
            tau_1 = self.drive_torque(t_s) if self.drive_torque is not None else 0.0
        tau_2 = -self.load(t_s) if self.load is not None else 0.0
        return tau_1, tau_2


@dataclass(frozen=True)
class BenchRecord:
    """One run, one row per tick (start-of-tick measurements, SI)."""

    t_s: np.ndarray
    theta_1: np.ndarray  # true angles / rates (simulator state)
    theta_2: np.ndarray
    omega_1: np.ndarray
    omega_2: np.ndarray
    est_theta_1: np.ndarray  # what the rig measures (estimator on the counts)
    est_theta_2: np.ndarray
    est_omega_1: np.ndarray
    est_omega_2: np.ndarray
    torque_1: np.ndarray  # transducer readings (N·m, applied in +θ direction)
    torque_2: np.ndarray
    current_a: np.ndarray  # true loop current at the end of each tick
    alpha: np.ndarray  # duty commanded for the tick
    p_sup_w: np.ndarray  # mean e_bridge·i over each tick ([LI] Eq. 17)
    motor_torque_1: np.ndarray  # handle-side torques of the motor/gear units
    motor_torque_2: np.ndarray


def run_bench(
    params: RigParams,
    bench: Bench,
    duration_s: float,
    *,
    assist: Assist = Assist.CONTROLLER,
    gains: ControllerGains | None = None,
    options: ControllerOptions | None = None,
    dt_s: float = 1e-3,
) -> BenchRecord:
    """Run the bench for ``duration_s`` and record every tick."""
    rig = SimRig(params, bench, dt_s)
    rig.configure()
    rig.activate()
    est_1 = CountsEstimator(params.gear_ratio_1, dt_s)
    est_2 = CountsEstimator(params.gear_ratio_2, dt_s)
    ctrl = MasterSlaveController(gains, dt_s, options)
    n = round(duration_s / dt_s)
    cols = np.zeros((16, n))
    ph = rig.physics
    info = ph.info
    use_ctrl = assist is Assist.CONTROLLER
    for k in range(n):
        s = rig.read()
        th1, w1, _ = est_1.update(s.counts_1)
        th2, w2, _ = est_2.update(s.counts_2)
        alpha = ctrl.update(th1, w1, th2, w2) if use_ctrl else 0.0
        row = (
            s.t_s, ph.theta_1, ph.theta_2, ph.omega_1, ph.omega_2, th1, th2, w1, w2,
            s.torque_1_nm if s.torque_1_nm is not None else math.nan,
            s.torque_2_nm if s.torque_2_nm is not None else math.nan,
        )  # fmt: skip
        rig.write(Command(duty=alpha, bridge_enabled=True, relay_closed=True))
        cols[:11, k] = row
        cols[11, k] = ph.i
        cols[12, k] = alpha
        cols[13, k] = info.p_sup_mean_w
        cols[14, k] = info.motor_torque_1_nm
        cols[15, k] = info.motor_torque_2_nm
    return BenchRecord(*cols)


def ramp(t0: float, t1: float, v0: float, v1: float) -> Profile:
    """v0 before t0, linear to v1 at t1, v1 after."""

    def f(t: float) -> float:
        if t <= t0:
            return v0
        if t >= t1:
            return v1
        return v0 + (v1 - v0) * (t - t0) / (t1 - t0)

    return f


def moving_average(x: np.ndarray, width: int) -> np.ndarray:
    """Centred moving average (edges shortened), for noisy transducer channels."""
    if width <= 1:
        return x.copy()
    kernel = np.ones(width) / width
    num = np.convolve(x, kernel, mode="same")
    den = np.convolve(np.ones_like(x), kernel, mode="same")
    return np.asarray(num / den)
