"""Everything that names a metric derives from the catalogue (training/catalogue.py):
the ingest's columns, the stored model, the API's task metrics, the data dictionary, the
export columns and the front end's generated constants (issue 15 item 3)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
from pydantic import TypeAdapter, ValidationError

from backend.db.models import TaskAttempt
from backend.schemas.dashboards import MetricKey
from backend.schemas.sessions import TaskMetricsOut
from backend.services import data_dictionary, exports
from backend.services.metric_catalogue_ts import metric_catalogue_typescript
from training import catalogue

ROOT = Path(__file__).resolve().parents[2]

NEW = catalogue.MetricSpec(
    key="grip_force_n",
    label="Grip force",
    symbol="F_g",
    unit="N",
    display_unit="N",
    better="higher",
    source="(test)",
    definition="mean grip force",
    explanation="How hard the hand held the handle.",
    si_field="grip_force_n",
    si_unit="N",
)


def test_generated_frontend_module_is_current() -> None:
    """`make openapi` writes it; edit training/catalogue.py and rerun, never the file."""
    path = ROOT / "frontend" / "src" / "metricCatalogue.gen.ts"
    assert path.read_text() == metric_catalogue_typescript()


def test_every_metric_is_a_task_attempts_column_and_an_api_field() -> None:
    columns = set(TaskAttempt.__table__.columns.keys())
    assert set(catalogue.metric_keys()) <= columns
    assert tuple(TaskMetricsOut.model_fields) == catalogue.metric_keys()


def test_dashboard_metric_choice_is_the_catalogue() -> None:
    check = TypeAdapter(MetricKey)
    for key in catalogue.dashboard_keys():
        assert check.validate_python(key) == key
    with pytest.raises(ValidationError, match="unknown metric"):
        check.validate_python("theta_md_deg")  # stored, but not a dashboard metric
    assert check.json_schema()["enum"] == list(catalogue.dashboard_keys())


def test_a_new_catalogue_entry_appears_in_the_data_dictionary_exports_and_frontend(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(catalogue, "METRICS", (*catalogue.METRICS, NEW))
    doc = data_dictionary.data_dictionary_markdown()
    assert "| grip_force_n | N | mean grip force | (test) |" in doc
    table = exports.MetricsTable(rows=[], with_session=False)
    assert table.columns[-2:] == [("grip_force_n", "N"), ("metrics_error", "—")]
    ts = metric_catalogue_typescript()
    assert "  grip_force_n: {" in ts and '"How hard the hand held the handle."' in ts
    # offered on the dashboards once it says so
    monkeypatch.setattr(
        catalogue, "METRICS", (*catalogue.METRICS[:-1], dataclasses.replace(NEW, dashboard=True))
    )
    assert TypeAdapter(MetricKey).validate_python("grip_force_n") == "grip_force_n"
    assert "grip_force_n" in metric_catalogue_typescript().split("DASHBOARD_METRICS")[1]


def test_data_dictionary_lists_every_metric_with_unit_and_source() -> None:
    doc = (ROOT / "docs" / "data-dictionary.md").read_text()
    for m in catalogue.METRICS:
        assert f"| {m.key} | {m.unit} | {m.definition} | {m.source} |" in doc
