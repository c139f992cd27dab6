"""The template names the contracts publish are the templates training builds."""

from __future__ import annotations

from contracts.protocols import TEMPLATE_NAMES
from training.protocol import TEMPLATES


def test_every_template_name_has_a_specification_named_alike() -> None:
    assert sorted(TEMPLATES) == list(TEMPLATE_NAMES)
    assert all(spec.name == name for name, spec in TEMPLATES.items())
