"""Rig interface shared by the simulator and the serial rig.

Lifecycle follows ros2_control's hardware components (DESIGN.md §5):
unconfigured → inactive (sensing only, no assistance) → active (commands
allowed) → finalized. The loop calls ``read()`` then ``write()`` once per tick;
``write`` returns the command actually applied, which is what gets recorded.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

if TYPE_CHECKING:  # the rig layer never needs them at run time
    from gateway.control.safety import SafetyLimits
    from training.envelope import Envelope

__all__ = [
    "COUNTS_PER_MOTOR_REV",
    "SAFE_COMMAND",
    "Command",
    "LifecycleError",
    "Rig",
    "RigState",
    "SensorSample",
    "StatusBits",
]

#: 512-line encoder read in quadrature (SPEC §1.1).
COUNTS_PER_MOTOR_REV = 2048


class RigState(enum.StrEnum):
    UNCONFIGURED = "unconfigured"
    INACTIVE = "inactive"
    ACTIVE = "active"
    FINALIZED = "finalized"


class StatusBits(enum.IntFlag):
    """Status word reported by the rig each frame (firmware and simulator alike)."""

    NONE = 0
    RELAY_CLOSED = 1 << 0
    BRIDGE_ENABLED = 1 << 1
    CURRENT_LIMITED = 1 << 2  # the H-bridge is clipping the loop current
    FIRMWARE_FAULT = 1 << 3  # firmware-side safety latched (watchdog, limits)
    WATCHDOG_EXPIRED = 1 << 4
    ESTOP_BUTTON = 1 << 5  # hardware e-stop pressed
    TORQUE_CHANNELS = 1 << 6  # torque transducer channels are valid


@dataclass(frozen=True, slots=True)
class SensorSample:
    """One tick of raw measurements, as a real rig reports them.

    Encoder counts are motor-side counts (COUNTS_PER_MOTOR_REV per motor
    revolution); the handle angle is counts / (COUNTS_PER_MOTOR_REV · N) · 2π.
    Both terminals are measured in their own frame so mirror motion gives
    equal angles.
    """

    seq: int
    t_s: float  # rig (firmware or simulated) timestamp
    counts_1: int
    counts_2: int
    loop_current_a: float
    status: StatusBits
    torque_1_nm: float | None = None  # handle-side transducer, when fitted
    torque_2_nm: float | None = None


@dataclass(frozen=True, slots=True)
class Command:
    """Host → rig command for one tick.

    duty ∈ [−1, 1]: sign is the H-bridge direction, |duty| the PWM duty
    (e_sup = duty · U_s, SPEC §2).
    """

    duty: float = 0.0
    bridge_enabled: bool = False
    relay_closed: bool = False
    clear_fault: bool = False


#: Both handles free: relay open (motors disconnected), bridge disabled.
SAFE_COMMAND = Command(duty=0.0, bridge_enabled=False, relay_closed=False)


class LifecycleError(RuntimeError):
    """A lifecycle transition or call that is not allowed in the current state."""


class Rig:
    """Base class: subclasses implement the ``_on_*`` hooks and ``_read``/``_write``.

    The optional features a rig may have are declared here with the value a rig
    without them has, so the gateway asks every rig the same way (no probing
    with ``getattr``, no class-name checks): a subclass that has one sets it.
    """

    #: Gear ratio per side (handle 1, handle 2); needed to convert counts to angle.
    gear_ratios: tuple[float, float] = (66.0, 66.0)
    #: A simulator (``hello.rig`` "sim", self-clocked by default, limbs the browser
    #: can drive) rather than hardware behind a link (device-clocked).
    simulated: ClassVar[bool] = False
    #: The rig's own position limits (a firmware's hard stops), when it reports
    #: them: the gateway's envelope never reaches beyond them. None: not reported.
    hard_limits: Envelope | None = None
    #: H-bridge supply U_s (V, [LI] Eq. 17); SPEC §1.1's value unless the rig knows better.
    supply_voltage_v: float = 12.0
    #: Motor torque constant kT = kE (N·m/A, SPEC §1.1), for the recorded η_E.
    torque_constant_nm_per_a: float = 0.0199

    def __init__(self) -> None:
        self._state = RigState.UNCONFIGURED

    @property
    def state(self) -> RigState:
        return self._state

    @property
    def connected(self) -> bool:
        """Whether the link to the rig is up; a simulator has no link to lose."""
        return True

    def link_counters(self) -> Mapping[str, int] | None:
        """The link's counters (frames lost, CRC errors, ...) for ``state.loop.comms``
        (any thread); None: the rig has no link (a simulator)."""
        return None

    def send_limits(self, limits: SafetyLimits) -> None:
        """Load ``limits`` into the rig's own backstop (a firmware's), if it has one.

        Raises ValueError when the rig refuses them. The default has no backstop:
        the host supervisor is the only one.
        """

    # --- lifecycle ---------------------------------------------------------
    def configure(self) -> None:
        self._require(RigState.UNCONFIGURED)
        self._on_configure()
        self._state = RigState.INACTIVE

    def activate(self) -> None:
        self._require(RigState.INACTIVE)
        self._on_activate()
        self._state = RigState.ACTIVE

    def deactivate(self) -> None:
        self._require(RigState.ACTIVE)
        self._write(SAFE_COMMAND)
        self._on_deactivate()
        self._state = RigState.INACTIVE

    def finalize(self) -> None:
        if self._state is RigState.FINALIZED:
            return
        if self._state is RigState.ACTIVE:
            self._write(SAFE_COMMAND)
        self._on_finalize()
        self._state = RigState.FINALIZED

    # --- per tick ----------------------------------------------------------
    def read(self) -> SensorSample:
        if self._state not in (RigState.INACTIVE, RigState.ACTIVE):
            raise LifecycleError(f"read() in state {self._state}")
        return self._read()

    def write(self, command: Command) -> Command:
        """Apply ``command`` and return what was actually applied.

        While inactive only the safe state can be applied (sensing only, no
        assistance), whatever was asked.
        """
        if self._state is RigState.ACTIVE:
            return self._write(command)
        if self._state is RigState.INACTIVE:
            return self._write(Command(clear_fault=command.clear_fault))
        raise LifecycleError(f"write() in state {self._state}")

    # --- hooks -------------------------------------------------------------
    def _on_configure(self) -> None:
        pass

    def _on_activate(self) -> None:
        pass

    def _on_deactivate(self) -> None:
        pass

    def _on_finalize(self) -> None:
        pass

    def _read(self) -> SensorSample:
        raise NotImplementedError

    def _write(self, command: Command) -> Command:
        raise NotImplementedError

    def _require(self, expected: RigState) -> None:
        if self._state is not expected:
            raise LifecycleError(f"expected state {expected}, rig is {self._state}")
