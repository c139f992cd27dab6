"""The metric catalogue (training/catalogue.py) against the metrics it describes."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from training import catalogue, stats
from training.metrics import TaskMetrics, compute_task_metrics


def _task(torques: bool) -> TaskMetrics:
    t = np.arange(2000) / 1000.0
    ref = 0.5 * np.sin(t)
    w = 0.5 * np.cos(t)
    extra = (
        {"torque_in_nm": 0.2 + 0.1 * np.sin(3 * t), "torque_out_nm": 0.1 * np.sin(3 * t)}
        if torques
        else None
    )
    return compute_task_metrics(
        t, ref, w, ref + 0.01, ref + 0.03, w, w + 0.02, math.radians(4.0), torques=extra
    )


def test_every_entry_names_a_task_metrics_field_and_its_edge_value() -> None:
    fields = {f.name for f in dataclasses.fields(TaskMetrics)}
    m = _task(torques=True)
    edge = m.to_dict()
    for spec in catalogue.METRICS:
        assert spec.si_field in fields, spec.key
        si = getattr(m, spec.si_field)
        expected = None if si is None else pytest.approx(si * spec.edge_scale)
        assert edge[spec.key] == expected, spec.key
        assert spec.better in ("higher", "lower")
        assert spec.label and spec.definition and spec.explanation and spec.source


def test_to_dict_has_the_catalogue_keys_torque_ones_only_with_torques() -> None:
    without = _task(torques=False).to_dict()
    torque_keys = {s.key for s in catalogue.METRICS if s.needs_torques}
    assert set(catalogue.metric_keys()) - torque_keys <= set(without)
    assert not torque_keys & set(without)
    assert set(catalogue.metric_keys()) <= set(_task(torques=True).to_dict())


def test_units_follow_the_key_suffix() -> None:
    for spec in catalogue.METRICS:
        if spec.key.endswith("_deg"):
            assert (spec.unit, spec.display_unit, spec.si_unit) == ("deg", "°", "rad")
            assert spec.edge_scale == pytest.approx(180 / math.pi)
        elif spec.key.endswith("_dps"):
            assert (spec.unit, spec.display_unit, spec.si_unit) == ("deg/s", "°/s", "rad/s")
        else:
            assert spec.edge_scale == 1.0


def test_lookups_and_the_phase_keys() -> None:
    assert len(set(catalogue.metric_keys())) == len(catalogue.METRICS)
    assert catalogue.metric("theta_sd_deg").title == "Band error spread (θ_SD)"
    with pytest.raises(KeyError, match="nope"):
        catalogue.metric("nope")
    assert set(catalogue.PHASE_CHANGE_KEYS) <= set(catalogue.dashboard_keys())
    assert stats.PHASE_CHANGE_KEYS == catalogue.PHASE_CHANGE_KEYS
    assert catalogue.dashboard_keys()[0] == "score"
