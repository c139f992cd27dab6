"""One builder for the rig and its tick engine, for every way the gateway starts.

``python -m gateway`` (:class:`gateway.app.GatewayApp`), batch mode
(``python -m gateway run-protocol``, :mod:`gateway.batch`), the serial probe
(:mod:`gateway.probe`), the tick benchmark (``python -m gateway
bench``, :mod:`gateway.loop.bench`; bench/ runs a GatewayApp) and the tests build
the rig here, so a change to how a rig is put together (the simulated limbs, the
serial handshake, the loop mode a rig runs in) reaches all of them (issue 15
item 4: there were four copies).

::

    build_rig("sim" | "serial:PATH", ...)  →  RigParts(rig, switch, hooks)
    build_engine(rig, ...)                 →  TickEngine (not yet opened)
    build_lsl(engine, settings, spec)      →  LslPublisher | None (DUET_LSL / --lsl)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

from gateway.control.safety import SafetyLimits
from gateway.engine import DriveMode, TickEngine
from gateway.loop.scheduler import LoopMode
from gateway.rig.base import Rig

if TYPE_CHECKING:
    from gateway.lsl import LslPublisher
    from gateway.rig.serial.driver import SerialRigConfig
    from gateway.rig.sim.subject import SubjectConfig
    from gateway.rig.sim.switch import DriverSwitch
    from gateway.session.runner import TaskHooks
    from gateway.settings import GatewaySettings

__all__ = [
    "ConfigError",
    "RigKind",
    "RigParts",
    "build_engine",
    "build_lsl",
    "build_rig",
    "build_serial",
    "build_sim",
    "default_loop_mode",
    "parse_rig",
]

RigKind = Literal["sim", "serial"]


class ConfigError(Exception):
    """Bad configuration or an unusable rig: the CLI exits with status 2."""


@dataclass(frozen=True)
class RigParts:
    """A configured rig and, for the simulator, who drives its limbs."""

    rig: Rig
    #: The simulator's limbs: the virtual subject or the browser (None: a real rig).
    switch: DriverSwitch | None = None
    #: What the protocol runner tells the limbs at each task (None: nothing to tell).
    hooks: TaskHooks | None = None

    @property
    def kind(self) -> RigKind:
        return "sim" if self.rig.simulated else "serial"


def parse_rig(text: str) -> tuple[RigKind, str | None]:
    """``sim`` → ("sim", None); ``serial:PATH`` → ("serial", PATH); else ConfigError."""
    if text == "sim":
        return "sim", None
    if text.startswith("serial:") and len(text) > len("serial:"):
        return "serial", text.removeprefix("serial:")
    raise ConfigError(f"--rig: expected 'sim' or 'serial:PORT', got {text!r}")


def build_sim(
    seed: int = 0, *, browser: bool = False, subject: SubjectConfig | None = None
) -> RigParts:
    """The simulator with both limb drivers: the virtual subject and the browser's limb.

    ``browser``: the browser drives from the start (``--interactive``); either
    way a ``limb_input`` or ``set_driver`` can hand the limb over. ``subject``:
    the virtual subject's parameters (default: seeded with ``seed``, unimpaired).
    """
    # Lazy: a serial gateway never loads the simulator.
    from gateway.rig.sim.interactive import InteractiveLimb
    from gateway.rig.sim.params import RigParams
    from gateway.rig.sim.rig import SimRig
    from gateway.rig.sim.subject import SubjectConfig, VirtualSubject, gravity_from_params
    from gateway.rig.sim.switch import DriverSwitch
    from gateway.session.sim_hooks import SwitchHooks

    params = RigParams(seed=seed)
    gravity = gravity_from_params(params)
    limbs = subject if subject is not None else SubjectConfig(seed=seed)
    virtual = VirtualSubject(limbs, gravity_torque=gravity)
    switch = DriverSwitch(
        virtual, InteractiveLimb(limbs=limbs, gravity_torque=gravity), browser=browser
    )
    return RigParts(SimRig(params, switch), switch, SwitchHooks(switch))


def build_serial(
    port: str, limits: SafetyLimits, config: SerialRigConfig | None = None
) -> RigParts:
    """Open and handshake the serial rig (before the engine: it needs the gear ratios).

    Raises ConfigError (one line) when the driver is missing or the rig does not answer.
    """
    # Lazy: the serial driver (and pyserial) are only needed for a real rig.
    try:
        from gateway.rig.serial import driver
    except ImportError as exc:
        raise ConfigError(
            f"--rig serial:{port}: the serial rig driver is not available ({exc})"
        ) from None
    rig = driver.SerialRig(port, limits, config)
    try:
        rig.configure()
    except driver.SerialRigError as exc:  # SerialPortError, HandshakeError, ...
        raise ConfigError(str(exc).splitlines()[0] if str(exc) else type(exc).__name__) from None
    return RigParts(rig)


def build_rig(
    spec: str,
    *,
    limits: SafetyLimits,
    seed: int = 0,
    browser: bool = False,
    serial_config: SerialRigConfig | None = None,
) -> RigParts:
    """``spec`` as ``--rig`` takes it: ``sim`` or ``serial:PATH``.

    ``limits`` are what a serial rig's firmware backstop starts from; the
    simulator has no backstop.
    """
    kind, port = parse_rig(spec)
    if kind == "sim":
        return build_sim(seed, browser=browser)
    assert port is not None
    return build_serial(port, limits, serial_config)


def default_loop_mode(rig: Rig) -> LoopMode:
    """A simulator keeps its own time; a real rig's frames pace the loop."""
    return LoopMode.SELF_CLOCKED if rig.simulated else LoopMode.DEVICE_CLOCKED


def build_engine(
    rig: Rig,
    *,
    mode: LoopMode | None = None,
    limits: SafetyLimits | None = None,
    drive_mode: DriveMode = DriveMode.FREE,
    **kwargs: Any,
) -> TickEngine:
    """The tick engine for ``rig``: ``mode`` None is the rig's own (see
    :func:`default_loop_mode`); the other arguments go to :class:`TickEngine`."""
    return TickEngine(
        rig, mode=mode or default_loop_mode(rig), limits=limits, drive_mode=drive_mode, **kwargs
    )


def build_lsl(
    engine: TickEngine, settings: GatewaySettings, rig_spec: str, *, enabled: bool | None = None
) -> LslPublisher | None:
    """The Lab Streaming Layer publisher of ``engine``'s ring, or None when LSL is off.

    ``enabled`` (``--lsl``) wins over ``settings.lsl`` (``DUET_LSL``). Nothing is
    loaded here: pylsl is imported on the publisher's own thread when it starts.
    """
    if not (settings.lsl if enabled is None else enabled):
        return None
    from gateway.lsl import LslPublisher, default_rig_name

    return LslPublisher(
        engine.ring,
        engine.dt_s,
        rig_name=settings.lsl_rig_name or default_rig_name(rig_spec),
        subject_code=settings.lsl_subject_code,
        session=settings.lsl_session,
    )
