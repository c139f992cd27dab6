"""Duet science core: references, protocols, metrics, statistics (SPEC §5–§8).

Pure and typed: numpy, scipy and pydantic only, no I/O (except the CLI in
:mod:`training.cli`). SI units inside (rad, rad/s, N·m, s); degrees only at the
public edge (schemas, ``TaskMetrics.to_dict``, the CLI).

Modules: :mod:`.schemas` (wire models), :mod:`.reference` (SPEC §5),
:mod:`.protocol` (SPEC §6), :mod:`.metrics` (SPEC §7 per task),
:mod:`.stats` (SPEC §7 across tasks and sessions; import it explicitly,
``from training.stats import rank_sum_test``, so light users do not pay for
importing scipy.stats).
"""

from __future__ import annotations

from .metrics import TaskMetrics, TorqueChannels, compute_task_metrics
from .protocol import TEMPLATES, Step, expand_protocol, get_template, needs_retry
from .reference import Reference, generate_reference, generate_task_set
from .schemas import ControlDirection, Mode, Pattern, PhaseSpec, ProtocolSpec, TaskParameters

__all__ = [
    "TEMPLATES",
    "ControlDirection",
    "Mode",
    "Pattern",
    "PhaseSpec",
    "ProtocolSpec",
    "Reference",
    "Step",
    "TaskMetrics",
    "TaskParameters",
    "TorqueChannels",
    "compute_task_metrics",
    "expand_protocol",
    "generate_reference",
    "generate_task_set",
    "get_template",
    "needs_retry",
]
