"""Duet science core: references, protocols, metrics, statistics, adaptation (SPEC §5–§8).

Pure and typed: numpy, scipy and pydantic only, no I/O (except the CLI in
:mod:`training.cli`). SI units inside (rad, rad/s, N·m, s); degrees only at the
public edge (schemas, ``TaskMetrics.to_dict``, the CLI).

Modules: :mod:`.schemas` (wire models), :mod:`.reference` (SPEC §5),
:mod:`.protocol` (SPEC §6), :mod:`.metrics` (SPEC §7 per task),
:mod:`.stats` (SPEC §7 across tasks and sessions; import it explicitly,
``from training.stats import rank_sum_test``, so light users do not pay for
importing scipy.stats), :mod:`.adaptation` (SPEC §8 adaptive difficulty and
subject-specific range).
"""

from __future__ import annotations

from .adaptation import (
    AdaptationConfig,
    AdjustmentRecord,
    Difficulty,
    DifficultyBounds,
    RangeOfMotion,
    SubjectLimits,
    adapt,
    apply_difficulty,
    subject_limits,
)
from .metrics import TaskMetrics, TorqueChannels, compute_task_metrics
from .protocol import TEMPLATES, Step, expand_protocol, get_template, needs_retry
from .reference import Reference, generate_reference, generate_task_set
from .schemas import ControlDirection, Mode, Pattern, PhaseSpec, ProtocolSpec, TaskParameters

__all__ = [
    "TEMPLATES",
    "AdaptationConfig",
    "AdjustmentRecord",
    "ControlDirection",
    "Difficulty",
    "DifficultyBounds",
    "Mode",
    "Pattern",
    "PhaseSpec",
    "ProtocolSpec",
    "RangeOfMotion",
    "Reference",
    "Step",
    "SubjectLimits",
    "TaskMetrics",
    "TaskParameters",
    "TorqueChannels",
    "adapt",
    "apply_difficulty",
    "compute_task_metrics",
    "expand_protocol",
    "generate_reference",
    "generate_task_set",
    "get_template",
    "needs_retry",
    "subject_limits",
]
