"""Validation experiments of SPEC §1.2, each a zero-argument callable returning a JSON-able dict.

``EXPERIMENTS`` maps the CLI names to the functions with their default
durations; the functions themselves take keyword arguments (durations,
sweeps) so tests can run them short. Every figure is reported next to the
paper's (docs/validation.md discusses where and why they differ).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from gateway.experiments.energy import energy_recycling, steady_state
from gateway.experiments.force import force_sensing, gear_combinations, tracking_precision
from gateway.experiments.stability import frequency_limit, stability_margins

__all__ = [
    "EXPERIMENTS",
    "energy_recycling",
    "force_sensing",
    "frequency_limit",
    "gear_combinations",
    "stability_margins",
    "steady_state",
    "tracking_precision",
]

EXPERIMENTS: dict[str, Callable[[], dict[str, Any]]] = {
    "gear-combinations": gear_combinations,
    "force-sensing": force_sensing,
    "steady-state": steady_state,
    "energy-recycling": energy_recycling,
    "tracking-precision": tracking_precision,
    "stability-margins": stability_margins,
    "frequency-limit": frequency_limit,
}

try:  # the safety experiment belongs to the control engineer; register it when present
    from gateway.experiments.safety import safety_experiment as _safety
except ImportError:  # pragma: no cover - absent until written
    pass
else:
    EXPERIMENTS["safety"] = _safety
