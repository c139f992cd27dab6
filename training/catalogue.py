"""The metric catalogue: one entry per per-task metric of SPEC §7 (issue 15 item 3).

Every place that names a metric derives from :data:`METRICS`: the ingest's
columns, the data dictionary, the dashboards' metric lists, the cohort's metric
choices, the export columns and, through generated constants
(``frontend/src/metricCatalogue.gen.ts``), the front end's labels, units and
glossary. Adding an entry here (and its column in ``task_attempts``) is the
whole change for a new metric.

SI inside: :class:`training.metrics.TaskMetrics` holds ``si_field`` in
``si_unit`` (rad, rad/s); the public edge (API, exports, pages) shows ``key``
in ``unit``, degrees for angles — ``key`` = ``si_field`` × ``edge_scale``.

Pure data: nothing but the standard library.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

__all__ = [
    "METRICS",
    "PHASE_CHANGE_KEYS",
    "Better",
    "MetricSpec",
    "dashboard_keys",
    "dashboard_metrics",
    "metric",
    "metric_keys",
]

Better = Literal["higher", "lower"]

_DEG = 180.0 / math.pi


@dataclass(frozen=True)
class MetricSpec:
    """What one metric is, everywhere it is shown or stored."""

    #: Column and JSON key at the public edge (``theta_sd_deg``): the unit is in the name.
    key: str
    #: Plain words, shown first ("Band error spread").
    label: str
    #: The paper's symbol, shown after the words ("θ_SD"); "" when there is none.
    symbol: str
    #: Unit of ``key`` as the data dictionary writes it: deg, deg/s, 0–100, 1 (dimensionless), %.
    unit: str
    #: Unit as the pages show it beside a value or a heading ("°"; "" for none).
    display_unit: str
    #: Which way is an improvement.
    better: Better
    #: Where the definition comes from (SPEC §7 and the seed papers).
    source: str
    #: The equation, as the data dictionary states it.
    definition: str
    #: One or two sentences a therapist can read aloud.
    explanation: str
    #: Field of :class:`training.metrics.TaskMetrics` holding the SI value.
    si_field: str
    #: Unit of ``si_field`` (rad, rad/s, or the edge unit when no conversion applies).
    si_unit: str
    #: ``key`` = ``si_field`` × ``edge_scale`` (180/π for angles, 1 otherwise).
    edge_scale: float = 1.0
    #: Shown on the subject dashboard, the session report and offered for cohorts.
    dashboard: bool = False
    #: Only defined when the task has torque channels ([LI] Eq. 13, 16, 20).
    needs_torques: bool = False
    #: Decimals the pages show.
    decimals: int = 2

    @property
    def title(self) -> str:
        """The words, then the symbol in brackets: "Band error spread (θ_SD)"."""
        return f"{self.label} ({self.symbol})" if self.symbol else self.label


def _entry(
    key: str,
    *,
    label: str,
    symbol: str,
    better: Better,
    source: str,
    definition: str,
    explanation: str,
    unit: str = "",
    display_unit: str = "",
    dashboard: bool = False,
    needs_torques: bool = False,
    decimals: int = 2,
) -> MetricSpec:
    """An entry. An angle (``_deg``) is ``_rad`` inside, an angular speed (``_dps``)
    ``_rad_s``: converted at the edge, with the units that go with them. Any other metric
    is stored as computed, in ``unit``."""
    si_field, si_unit, scale = key, unit, 1.0
    if key.endswith("_deg"):
        unit, display_unit, si_unit, si_field, scale = "deg", "°", "rad", key[:-4] + "_rad", _DEG
    elif key.endswith("_dps"):
        unit, display_unit, si_unit = "deg/s", "°/s", "rad/s"
        si_field, scale = key[:-4] + "_rad_s", _DEG
    return MetricSpec(
        key=key,
        label=label,
        symbol=symbol,
        unit=unit,
        display_unit=display_unit,
        better=better,
        source=source,
        definition=definition,
        explanation=explanation,
        si_field=si_field,
        si_unit=si_unit,
        edge_scale=scale,
        dashboard=dashboard,
        needs_torques=needs_torques,
        decimals=decimals,
    )


#: Every per-task metric, in the order of the metrics table and the data dictionary.
METRICS: tuple[MetricSpec, ...] = (
    _entry(
        "score",
        unit="0–100",
        display_unit="0–100",
        label="Score",
        symbol="",
        better="higher",
        source="[LI] Eq. 22, [LI13] Eq. 1",
        definition="100 − 40·θ_rms/(2d/3), θ_rms = RMS(θ_ref − θ_s), clamped; 60 = pass",
        explanation="How closely the handle followed the moving target: 100 is perfect "
        "tracking, 60 is a pass. It falls as the average distance from the target grows.",
        dashboard=True,
        decimals=1,
    ),
    _entry(
        "theta_bar_deg",
        label="Mean band error",
        symbol="θ̄",
        better="lower",
        source="[LI] Eq. 23, 26",
        definition="mean band error θ̄ = mean(δθ), δθ = distance outside the band",
        explanation="On average, how far the handle was outside the target band. 0 means it "
        "stayed inside the band the whole task.",
        dashboard=True,
    ),
    _entry(
        "theta_sd_deg",
        label="Band error spread",
        symbol="θ_SD",
        better="lower",
        source="[LI] Eq. 24",
        definition="band RMS error θ_SD = sqrt(mean(δθ²))",
        explanation="The root-mean-square of the distance outside the band: large when the "
        "handle left the band far or often. (The paper calls it SD; it is an RMS.)",
        dashboard=True,
    ),
    _entry(
        "omega_sd_dps",
        label="Speed error",
        symbol="ω_SD",
        better="lower",
        source="[LI] Eq. 25",
        definition="velocity RMS error ω_SD = RMS(ω_ref − ω_s)",
        explanation="The root-mean-square difference between the target speed and the "
        "handle speed.",
        dashboard=True,
    ),
    _entry(
        "theta_md_deg",
        label="Mean position deviation",
        symbol="θ_MD",
        better="lower",
        source="[LI] Eq. 27",
        definition="θ_MD = mean |(θ_ref − θ_s)·cos α|, α = arctan ω_ref",
        explanation="The average distance between the target and the handle, measured "
        "across the target's path.",
    ),
    _entry(
        "omega_md_dps",
        label="Mean speed deviation",
        symbol="ω_MD",
        better="lower",
        source="[LI] Eq. 28",
        definition="ω_MD = mean |ω_ref − ω_s|",
        explanation="The average difference between the target speed and the handle speed.",
    ),
    _entry(
        "theta_rms_deg",
        label="Tracking error",
        symbol="θ_rms",
        better="lower",
        source="[LI] Eq. 22",
        definition="θ_rms = RMS(θ_ref − θ_s), the score's input",
        explanation="The root-mean-square distance between the target and the handle; the "
        "score is computed from it.",
    ),
    _entry(
        "max_gap_deg",
        label="Largest gap between the hands",
        symbol="",
        better="lower",
        source="[LI] §3.3.4",
        definition="master–slave tracking error max |θ1 − θ2|",
        explanation="The largest difference between the two handles' angles during the task.",
    ),
    _entry(
        "max_gap_dps",
        label="Largest speed gap between the hands",
        symbol="",
        better="lower",
        source="[LI] §3.3.4",
        definition="master–slave tracking error max |ω1 − ω2|",
        explanation="The largest difference between the two handles' speeds during the task.",
    ),
    _entry(
        "rom_deg",
        label="Range of motion used",
        symbol="ROM",
        better="higher",
        source="[KIM] Eq. 5",
        definition="range of motion max θ_s − min θ_s",
        explanation="The largest minus the smallest handle angle reached during the task.",
        dashboard=True,
        decimals=1,
    ),
    _entry(
        "travel_deg",
        label="Travel distance",
        symbol="",
        better="higher",
        source="[KIM] Eq. 6",
        definition="travel distance Σ|Δθ_s|",
        explanation="How far the handle moved in total during the task, adding up every "
        "back-and-forth movement.",
        dashboard=True,
        decimals=0,
    ),
    _entry(
        "efficiency_index",
        unit="1",
        display_unit="",
        label="Efficiency index",
        symbol="EI",
        better="higher",
        source="[KIM] Eq. 10–12",
        definition="1-DOF efficiency index, mean over the task (docs/metrics.md)",
        explanation="From 0 to 1: high when both handles move together, close to the target "
        "and while actually moving; it falls with a gap between the hands, a large tracking "
        "error, or pauses.",
        dashboard=True,
        decimals=3,
    ),
    _entry(
        "force_sensing_coefficient",
        unit="1",
        display_unit="",
        label="Force sensing coefficient",
        symbol="λ_T",
        better="higher",
        source="[LI] Eq. 16",
        definition="λ_T: slope of T_in on T_out (torque channels only)",
        explanation="How much of a change of the load torque at the driven handle is felt at "
        "the driving one; only with torque channels.",
        needs_torques=True,
        decimals=3,
    ),
    _entry(
        "eta_e_pct",
        unit="%",
        display_unit="%",
        label="Energy recycling efficiency",
        symbol="η_E",
        better="higher",
        source="[LI] Eq. 13",
        definition="energy recycling efficiency η_E (torque channels only)",
        explanation="The share of the slave motor's power that the subject's own movement "
        "supplies; only with torque channels.",
        needs_torques=True,
        decimals=1,
    ),
    _entry(
        "eta_sys_pct",
        unit="%",
        display_unit="%",
        label="System efficiency",
        symbol="η_sys",
        better="higher",
        source="[LI] Eq. 20",
        definition="system efficiency η_sys (torque channels only)",
        explanation="Output power over input power of the whole rig; only with torque channels.",
        needs_torques=True,
        decimals=1,
    ),
)

if len({m.key for m in METRICS}) != len(METRICS):  # pragma: no cover - a catalogue typo
    raise RuntimeError("duplicate metric key in training.catalogue.METRICS")

#: Metrics compared first vs last in [LI] Table VI (and Hotelling's T², SPEC §7).
PHASE_CHANGE_KEYS: tuple[str, ...] = ("theta_bar_deg", "theta_sd_deg", "omega_sd_dps")

# The functions below read METRICS when called (not a copy made at import), so every
# consumer sees the same catalogue.


def metric_keys() -> tuple[str, ...]:
    """Every metric key, in catalogue order (the metrics table's columns)."""
    return tuple(m.key for m in METRICS)


def metric(key: str) -> MetricSpec:
    """The entry for ``key``; KeyError names an unknown key."""
    for m in METRICS:
        if m.key == key:
            return m
    raise KeyError(f"unknown metric {key!r}")


def dashboard_metrics() -> tuple[MetricSpec, ...]:
    """The metrics of the dashboards, the session report and the cohort choices, in order."""
    return tuple(m for m in METRICS if m.dashboard)


def dashboard_keys() -> tuple[str, ...]:
    """Keys of :func:`dashboard_metrics`."""
    return tuple(m.key for m in METRICS if m.dashboard)
