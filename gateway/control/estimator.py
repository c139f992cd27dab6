"""Angle, velocity and acceleration of one terminal from its encoder counts.

The same code runs against the simulator and the serial rig (SPEC §1.1): the
rig only reports motor-side encoder counts, so everything the controller and
the safety supervisor see is estimated here.

* angle:        θ = counts · 2π / (COUNTS_PER_MOTOR_REV · N)   (handle side)
* velocity:     count difference per tick, then a first-order low-pass. One
                count per millisecond is 0.0465 rad/s at 66:1, so the raw
                difference is far too coarse to feed a derivative term.
* acceleration: difference of the *filtered* velocity over a window of tens of
                milliseconds (SPEC §3). Differencing the raw counts twice at
                1 kHz would quantise acceleration to ≈ 2,700 °/s² per count and
                trip the 500 °/s² limit on noise alone.

Hot path: pure Python floats, a fixed-size list used as a ring; no numpy
scalars and no allocation per call (DESIGN §4 tick budget).
"""

from __future__ import annotations

import math

from gateway.rig.base import COUNTS_PER_MOTOR_REV

__all__ = ["CountsEstimator", "lowpass_coefficient"]


def lowpass_coefficient(cutoff_hz: float, dt_s: float) -> float:
    """Smoothing factor a of y += a·(x − y) for a first-order low-pass.

    Exact discretisation of 1/(τs + 1) under a zero-order hold:
    a = 1 − exp(−dt/τ), τ = 1/(2π·f_c). ``cutoff_hz <= 0`` or ``inf`` means no
    filtering (a = 1), so the filter can be switched off from configuration.
    """
    if dt_s <= 0.0:
        raise ValueError(f"dt_s must be > 0, got {dt_s}")
    if cutoff_hz <= 0.0 or math.isinf(cutoff_hz):
        return 1.0
    tau = 1.0 / (2.0 * math.pi * cutoff_hz)
    return 1.0 - math.exp(-dt_s / tau)


class CountsEstimator:
    """Estimate (θ, ω, dω/dt) of one handle from motor-side encoder counts.

    Parameters
    ----------
    gear_ratio:
        Gearhead ratio N of this side (66 or 43 in [LI] Table IV).
    dt_s:
        Tick period; the estimator assumes one ``update`` per tick.
    velocity_cutoff_hz:
        Cutoff of the first-order low-pass on the count-difference velocity.
        Our choice: 100 Hz — 3° of phase at the ≈5 Hz crossover of the
        tracking loop, while attenuating the one-count jitter ~3×.
    accel_window_s:
        Window over which the filtered velocity is differenced for the
        acceleration estimate (SPEC §3: "tens of ms"). Our choice: 20 ms,
        which bounds quantisation noise to ≈ 100 °/s², well below 500 °/s².
    counts_per_motor_rev:
        Encoder resolution in quadrature counts per motor revolution.
    counts_modulus:
        If the counter wraps (e.g. a 32-bit firmware counter), its modulus;
        differences are then unwrapped. ``None``: counts are unbounded ints.
    """

    __slots__ = (
        "_a_vel",
        "_counts_modulus",
        "_dt",
        "_half_modulus",
        "_inv_window",
        "_last_counts",
        "_rad_per_count",
        "_rad_s_per_count",
        "_ring",
        "_ring_idx",
        "_ring_len",
        "_samples",
        "_total_counts",
        "accel_rad_s2",
        "omega_rad_s",
        "theta_rad",
    )

    def __init__(
        self,
        gear_ratio: float,
        dt_s: float = 1e-3,
        *,
        velocity_cutoff_hz: float = 100.0,
        accel_window_s: float = 0.020,
        counts_per_motor_rev: int = COUNTS_PER_MOTOR_REV,
        counts_modulus: int | None = None,
    ) -> None:
        if gear_ratio <= 0.0:
            raise ValueError(f"gear_ratio must be > 0, got {gear_ratio}")
        if dt_s <= 0.0:
            raise ValueError(f"dt_s must be > 0, got {dt_s}")
        if counts_per_motor_rev <= 0:
            raise ValueError(f"counts_per_motor_rev must be > 0, got {counts_per_motor_rev}")
        if accel_window_s < dt_s:
            raise ValueError(f"accel_window_s must be >= dt_s ({dt_s}), got {accel_window_s}")
        if counts_modulus is not None and counts_modulus <= 0:
            raise ValueError(f"counts_modulus must be > 0, got {counts_modulus}")
        self._dt = float(dt_s)
        self._rad_per_count = 2.0 * math.pi / (counts_per_motor_rev * float(gear_ratio))
        self._rad_s_per_count = self._rad_per_count / self._dt
        self._a_vel = lowpass_coefficient(velocity_cutoff_hz, self._dt)
        self._ring_len = max(1, round(accel_window_s / self._dt))
        self._inv_window = 1.0 / (self._ring_len * self._dt)
        self._counts_modulus = counts_modulus
        self._half_modulus = (counts_modulus // 2) if counts_modulus is not None else 0
        self._ring: list[float] = [0.0] * self._ring_len
        self._ring_idx = 0
        self._samples = 0
        self._last_counts = 0
        self._total_counts = 0
        self.theta_rad = 0.0
        self.omega_rad_s = 0.0
        self.accel_rad_s2 = 0.0

    @property
    def rad_per_count(self) -> float:
        """Handle angle of one encoder count (rad)."""
        return self._rad_per_count

    @property
    def primed(self) -> bool:
        """True once the acceleration window has been filled with real samples."""
        return self._samples > self._ring_len

    def reset(self) -> None:
        """Forget the history; the next ``update`` re-initialises at rest."""
        for k in range(self._ring_len):
            self._ring[k] = 0.0
        self._ring_idx = 0
        self._samples = 0
        self.omega_rad_s = 0.0
        self.accel_rad_s2 = 0.0

    def update(self, counts: int) -> tuple[float, float, float]:
        """Consume one tick's counts; return (θ rad, ω rad/s, dω/dt rad/s²)."""
        if self._samples == 0:
            # First sample: no difference yet, assume rest (velocity 0).
            self._last_counts = counts
            self._total_counts = counts
            self._samples = 1
            self.theta_rad = counts * self._rad_per_count
            return self.theta_rad, 0.0, 0.0
        diff = counts - self._last_counts
        self._last_counts = counts
        if self._counts_modulus is not None:
            # Unwrap a wrapping hardware counter: the true step per tick is
            # always far below half the modulus.
            half = self._half_modulus
            diff = (diff + half) % self._counts_modulus - half
            self._total_counts += diff
            total = self._total_counts
        else:
            total = counts
        self.theta_rad = total * self._rad_per_count
        omega = self.omega_rad_s + self._a_vel * (diff * self._rad_s_per_count - self.omega_rad_s)
        self.omega_rad_s = omega
        # Ring holds the last N filtered velocities; the oldest is replaced.
        idx = self._ring_idx
        oldest = self._ring[idx]
        self._ring[idx] = omega
        idx += 1
        self._ring_idx = 0 if idx == self._ring_len else idx
        self._samples += 1
        # Until the window has filled, ``oldest`` is the pre-filled rest
        # velocity (0), which is exactly the initial assumption, so the
        # difference is still a valid estimate.
        self.accel_rad_s2 = (omega - oldest) * self._inv_window
        return self.theta_rad, omega, self.accel_rad_s2
