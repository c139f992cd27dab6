"""What the contracts promise about their own imports, and the one rule they exist
for: the gateway and the backend never import each other (tests may import both)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from contracts.protocols import TEMPLATE_NAMES
from training.protocol import TEMPLATES

ROOT = Path(__file__).resolve().parents[2]


def _imports(package: str) -> list[tuple[str, str]]:
    found = []
    for path in sorted((ROOT / package).rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                found += [(str(path.relative_to(ROOT)), a.name) for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                found.append((str(path.relative_to(ROOT)), node.module))
    return found


def _ours(module: str) -> str | None:
    top = module.split(".")[0]
    return top if top in {"backend", "gateway", "training", "contracts"} else None


@pytest.mark.parametrize(("package", "other"), [("backend", "gateway"), ("gateway", "backend")])
def test_backend_and_gateway_never_import_each_other(package: str, other: str) -> None:
    assert [(f, m) for f, m in _imports(package) if _ours(m) == other] == []


def test_contracts_import_only_themselves_and_trainings_schemas() -> None:
    wrong = [
        (f, m) for f, m in _imports("contracts")
        if _ours(m) not in (None, "contracts") and m != "training.schemas"
    ]
    assert wrong == []


def test_every_template_name_has_a_specification_named_alike() -> None:
    assert sorted(TEMPLATES) == list(TEMPLATE_NAMES)
    assert all(spec.name == name for name, spec in TEMPLATES.items())
