"""Public API surface: __all__, docstrings, wire schema."""

from __future__ import annotations

import importlib
import inspect

import pytest

MODULES = [
    "training",
    "training.schemas",
    "training.reference",
    "training.protocol",
    "training.metrics",
    "training.stats",
    "training.cli",
]


@pytest.mark.parametrize("name", MODULES)
def test_all_names_exist_and_are_documented(name: str) -> None:
    mod = importlib.import_module(name)
    assert mod.__doc__
    assert hasattr(mod, "__all__")
    for attr in mod.__all__:
        obj = getattr(mod, attr)
        if inspect.isfunction(obj) or inspect.isclass(obj):
            assert obj.__doc__, f"{name}.{attr} has no docstring"


def test_contract_names() -> None:
    from training import metrics, protocol, reference, schemas, stats

    for n in ("TaskParameters", "Mode", "ControlDirection", "Pattern", "PhaseSpec", "ProtocolSpec"):
        assert hasattr(schemas, n)
    for n in ("generate_reference", "Reference", "generate_task_set"):
        assert hasattr(reference, n)
    for n in ("TEMPLATES", "get_template", "expand_protocol", "needs_retry", "Step"):
        assert hasattr(protocol, n)
    for n in ("compute_task_metrics", "TaskMetrics", "score", "band_error"):
        assert hasattr(metrics, n)
    for n in (
        "rank_sum_test",
        "paired_test",
        "hotelling_t2_one_sample",
        "hotelling_t2_two_sample",
        "first_order_fit",
        "relative_improvement",
        "phase_change",
    ):
        assert hasattr(stats, n)
    r = stats.rank_sum_test([1.0, 2.0], [3.0, 4.0])
    assert {"statistic", "pvalue", "exact"} <= set(vars(r))


def test_string_enums_compare_to_wire_values() -> None:
    from training.schemas import ControlDirection, Mode, Pattern

    assert Mode("passive-driven") == "passive-driven"
    assert {m.value for m in Mode} == {"passive-driven", "active-assisted", "active-resisted"}
    assert {d.value for d in ControlDirection} == {"left-to-right", "right-to-left"}
    assert {p.value for p in Pattern} == {"bimanual", "unilateral"}


def test_json_schemas_generate() -> None:
    from training.protocol import Step
    from training.schemas import ProtocolSpec, TaskParameters

    for model in (TaskParameters, ProtocolSpec, Step):
        schema = model.model_json_schema()
        assert schema["type"] == "object"
        assert schema.get("additionalProperties") is False
