"""Rig firmware emulator over a pseudo-terminal (``python -m gateway.emulator --pty``).

Thin I/O shell (:mod:`~gateway.emulator.shell`) around a sans-I/O firmware
(:mod:`~gateway.emulator.firmware`) that runs the simulator physics
(:mod:`gateway.rig.sim`) and speaks the serial protocol through the shared codec
(docs/serial-protocol.md), with seeded wire fault injection
(:mod:`~gateway.emulator.faults`) for the fault-injection tests.
"""

from gateway.emulator.faults import FaultInjector
from gateway.emulator.firmware import Firmware, FirmwareEvent
from gateway.emulator.process import EmulatorProcess
from gateway.emulator.shell import Emulator, PeriodicFault, PtyPort

__all__ = [
    "Emulator",
    "EmulatorProcess",
    "FaultInjector",
    "Firmware",
    "FirmwareEvent",
    "PeriodicFault",
    "PtyPort",
]
