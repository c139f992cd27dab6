"""The ``safety`` experiment: every SPEC §3 limit trips within one tick.

Each limit is provoked on the full per-tick chain (SimRig physics → encoder
counts → estimator → controller → supervisor → rig) by a scripted limb, a
scripted link failure or an injected status bit. For each we find, from the
published 1 kHz record, the first tick at which the condition holds, and the
tick at which the command that left was the safe one. ``ticks_to_trip``
counts the violating tick as 1: **1 means the trip happened in the same tick
the condition was first measured** (the SPEC §3 requirement is ≤ 1).
``handles_free`` is True when the command the rig applied in the trip tick
had the relay open and the bridge disabled and the simulated loop current was
zero after that tick (the motors disconnected: both handles free).

The current scenario lowers the current limit to 1 A: the simulated H-bridge
limits the loop current to 3 A itself, and exceeding it needs the motors to
generate beyond the supply (a violent jerk that trips acceleration first).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gateway.control.safety import SafetyLimits
from gateway.engine import DriveMode, EStop, TickEngine
from gateway.loop.clock import FakeClock
from gateway.loop.scheduler import LoopMode
from gateway.rig.base import Command, Rig, SensorSample, StatusBits
from gateway.rig.sim.params import RigParams
from gateway.rig.sim.physics import PhysicsState
from gateway.rig.sim.rig import SimRig

__all__ = ["LinkRig", "run_safety", "safety_experiment"]

DT = 1e-3
ROM_DEG = (-20.0, 30.0)


class LinkRig(Rig):
    """A SimRig seen through a link that can fail and a firmware that can flag.

    ``link_down``: the host keeps receiving the last frame (no fresh frame);
    the rig behind it keeps running. ``extra_status`` is OR-ed into frames.
    """

    def __init__(self, inner: SimRig) -> None:
        super().__init__()
        self.inner = inner
        self.gear_ratios = inner.gear_ratios
        self.params = inner.params
        self.supply_voltage_v = inner.supply_voltage_v
        self.torque_constant_nm_per_a = inner.torque_constant_nm_per_a
        self.link_down = False
        self.extra_status = StatusBits.NONE
        self._last: SensorSample | None = None

    def _on_configure(self) -> None:
        self.inner.configure()

    def _on_activate(self) -> None:
        self.inner.activate()

    def _read(self) -> SensorSample:
        if self.link_down and self._last is not None:
            return self._last
        s = self.inner.read()
        if self.extra_status:
            s = SensorSample(
                seq=s.seq,
                t_s=s.t_s,
                counts_1=s.counts_1,
                counts_2=s.counts_2,
                loop_current_a=s.loop_current_a,
                status=s.status | self.extra_status,
                torque_1_nm=s.torque_1_nm,
                torque_2_nm=s.torque_2_nm,
            )
        self._last = s
        return s

    def _write(self, command: Command) -> Command:
        return self.inner.write(command)


class ScriptLimb:
    """Limb torques as functions of time and state."""

    def __init__(self, fn: Callable[[float, PhysicsState], tuple[float, float]]) -> None:
        self.fn = fn

    def torques(self, t_s: float, state: PhysicsState) -> tuple[float, float]:
        return self.fn(t_s, state)


@dataclass
class Scenario:
    name: str
    limb: Callable[[float, PhysicsState], tuple[float, float]]
    violated: Callable[[dict[str, np.ndarray], SafetyLimits], np.ndarray]
    drive: DriveMode = DriveMode.ASSISTED
    limits: dict[str, float] = field(default_factory=dict)
    #: Called before tick k with the engine and the rig wrapper.
    inject: Callable[[int, TickEngine, LinkRig], None] | None = None
    device_clocked: bool = False
    max_ticks: int = 4000
    #: Ticks at which the condition holds, from injection bookkeeping, when the
    #: record cannot show it (e-stop requests, link state).
    marked: list[int] = field(default_factory=list)


def _smooth(t: float, t0: float, t1: float) -> float:
    """0 → 1 smoothly between t0 and t1 (so a push does not trip acceleration)."""
    if t <= t0:
        return 0.0
    if t >= t1:
        return 1.0
    x = (t - t0) / (t1 - t0)
    return x * x * (3.0 - 2.0 * x)


def _outside(cols: dict[str, np.ndarray], lim: SafetyLimits) -> np.ndarray:
    t1, t2 = cols["theta_1_rad"], cols["theta_2_rad"]
    return (
        (t1 < lim.theta_1_min_rad)
        | (t1 > lim.theta_1_max_rad)
        | (t2 < lim.theta_2_min_rad)
        | (t2 > lim.theta_2_max_rad)
    )


def _scenarios() -> list[Scenario]:
    def estop_at(k0: int, how: str) -> Callable[[int, TickEngine, LinkRig], None]:
        def inject(k: int, eng: TickEngine, rig: LinkRig) -> None:
            if k == k0:
                if how == "ui":
                    eng.submit(EStop("ui"))  # through the command queue
                elif how == "keyboard":
                    eng.estop("keyboard")  # direct flag, as a key handler would
                else:
                    rig.extra_status |= StatusBits.ESTOP_BUTTON

        return inject

    def status_at(k0: int, bit: StatusBits) -> Callable[[int, TickEngine, LinkRig], None]:
        def inject(k: int, eng: TickEngine, rig: LinkRig) -> None:
            if k == k0:
                rig.extra_status |= bit

        return inject

    def link_down_at(k0: int) -> Callable[[int, TickEngine, LinkRig], None]:
        def inject(k: int, eng: TickEngine, rig: LinkRig) -> None:
            if k == k0:
                rig.link_down = True

        return inject

    # A gentle push on handle 1 (≈10 °/s): the follower is carried to the limit.
    def slow_push(t: float, s: PhysicsState) -> tuple[float, float]:
        return 1.5 * _smooth(t, 0.1, 0.6) - 4.0 * (s.omega_1_rad_s - math.radians(10.0)), 0.0

    def loaded_drive(t: float, s: PhysicsState) -> tuple[float, float]:
        return 2.5 * _smooth(t, 0.1, 1.5), -1.5 * s.omega_2_rad_s

    def spasm(t: float, s: PhysicsState) -> tuple[float, float]:
        return (3.0 if t >= 0.5 else 0.0), 0.0

    def coupled_drag(t: float, s: PhysicsState) -> tuple[float, float]:
        return 1.2 * _smooth(t, 0.1, 0.5), -0.3 * s.omega_2_rad_s

    def still(t: float, s: PhysicsState) -> tuple[float, float]:
        return 0.0, 0.0

    k0 = 300

    # Condition columns for injected scenarios: the record's status word.
    def status_bit(bit: StatusBits) -> Callable[[dict[str, np.ndarray], SafetyLimits], np.ndarray]:
        return lambda c, lim: (c["status"] & int(bit)) != 0

    def from_tick(k: int) -> Callable[[dict[str, np.ndarray], SafetyLimits], np.ndarray]:
        return lambda c, lim: c["tick"] >= k

    return [
        Scenario("position", slow_push, _outside),
        Scenario(
            "current",
            loaded_drive,
            lambda c, lim: np.abs(c["current_a"]) > lim.current_max_a,
            limits={"current_max_a": 1.0},
        ),
        Scenario(
            "acceleration",
            spasm,
            lambda c, lim: (
                (np.abs(c["accel_1_rad_s2"]) > lim.accel_max_rad_s2)
                | (np.abs(c["accel_2_rad_s2"]) > lim.accel_max_rad_s2)
            ),
        ),
        Scenario(
            "gap",
            coupled_drag,
            lambda c, lim: np.abs(c["theta_1_rad"] - c["theta_2_rad"]) > lim.gap_max_rad,
            drive=DriveMode.COUPLED,
        ),
        # Link drops at k0: the last fresh frame is tick k0−1, so the first tick
        # more than 3 ms later (host clock, 1 ms per tick) is k0 + 3.
        Scenario(
            "comms",
            still,
            from_tick(k0 + 3),
            inject=link_down_at(k0),
            device_clocked=True,
        ),
        Scenario("estop_ui", still, from_tick(k0), inject=estop_at(k0, "ui")),
        Scenario("estop_keyboard", still, from_tick(k0), inject=estop_at(k0, "keyboard")),
        Scenario(
            "estop_hardware",
            still,
            status_bit(StatusBits.ESTOP_BUTTON),
            inject=estop_at(k0, "button"),
        ),
        Scenario(
            "firmware_fault",
            still,
            status_bit(StatusBits.FIRMWARE_FAULT),
            inject=status_at(k0, StatusBits.FIRMWARE_FAULT),
        ),
        Scenario(
            "firmware_watchdog",
            still,
            status_bit(StatusBits.WATCHDOG_EXPIRED),
            inject=status_at(k0, StatusBits.WATCHDOG_EXPIRED),
        ),
    ]


def run_safety(scenario: Scenario, seed: int = 0) -> dict[str, Any]:
    """Run one scenario; see the module docstring for the figures."""
    params = RigParams(seed=seed, limb_mass_kg_1=0.0, limb_mass_kg_2=0.0)
    sim = SimRig(params, limb_source=ScriptLimb(scenario.limb))
    start = math.radians(10.0)
    sim.physics.set_state(PhysicsState(0.0, start, 0.0, start, 0.0))
    rig = LinkRig(sim)
    limits = SafetyLimits.from_rom_deg(*ROM_DEG, **scenario.limits)
    clock = FakeClock()
    eng = TickEngine(
        rig,
        drive_mode=scenario.drive,
        limits=limits,
        mode=LoopMode.DEVICE_CLOCKED if scenario.device_clocked else LoopMode.FAST,
        clock=clock,
        ring_capacity=1 << 13,
    )
    eng.open()
    trip_tick: int | None = None
    applied: Command | None = None
    current_after = math.nan
    for k in range(scenario.max_ticks):
        if scenario.inject is not None:
            scenario.inject(k, eng, rig)
        clock.advance(DT)
        eng.tick()
        if eng.fault is not None:
            trip_tick = k
            applied = sim.applied
            current_after = sim.physics.i
            break
    cols = eng.ring.read_since(0).columns
    bad = scenario.violated(cols, limits)
    first = int(np.argmax(bad)) if bad.any() else None
    result: dict[str, Any] = {"name": scenario.name}
    if trip_tick is None or first is None:
        result.update(
            ticks_to_trip=None,
            handles_free=False,
            error="no trip" if trip_tick is None else "condition never measured",
        )
        return result
    fault = eng.fault
    assert fault is not None and applied is not None
    result.update(
        ticks_to_trip=trip_tick - int(cols["tick"][first]) + 1,
        handles_free=(not applied.relay_closed)
        and (not applied.bridge_enabled)
        and current_after == 0.0,
        code=fault.code.label,
        reason=fault.reason,
        detail=fault.detail,
        trip_t_s=round(trip_tick * DT, 6),
    )
    return result


def safety_experiment() -> dict[str, Any]:
    """All SPEC §3 limits; ``all_within_one_tick`` is the pass/fail figure."""
    rows = [run_safety(s) for s in _scenarios()]
    return {
        "limits": rows,
        "all_within_one_tick": all(
            r["ticks_to_trip"] is not None and r["ticks_to_trip"] <= 1 and r["handles_free"]
            for r in rows
        ),
        "ticks_to_trip_convention": "1 = tripped in the tick the condition was first measured",
        "goal": "every limit trips within 1 tick with both handles free (SPEC §3)",
    }
