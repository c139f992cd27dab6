"""Duet science core: references, protocols, metrics, statistics (SPEC §5–§8).

Pure and typed: numpy, scipy and pydantic only, no I/O. SI units inside
(rad, rad/s, N·m, s); degrees only at the public edge (schemas, ``to_dict``).
"""

from __future__ import annotations

from .schemas import ControlDirection, Mode, Pattern, PhaseSpec, ProtocolSpec, TaskParameters
from .reference import Reference, generate_reference, generate_task_set

__all__ = [
    "ControlDirection",
    "Mode",
    "Pattern",
    "PhaseSpec",
    "ProtocolSpec",
    "Reference",
    "TaskParameters",
    "generate_reference",
    "generate_task_set",
]
