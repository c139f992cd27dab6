"""The built-in protocol templates, by name: what a session may name as its
``protocol_name`` (backend), what ``start_protocol`` may name (gateway), and what
the console offers (front end). Their specifications are built by
``training.protocol.TEMPLATES``, one for each name here (tests/contracts hold
the two to the same set)."""

from __future__ import annotations

from typing import Final, Literal, TypeAlias

__all__ = ["TEMPLATE_NAMES", "TemplateName"]

TemplateName: TypeAlias = Literal[
    "adaptive-demo", "quick-demo", "training-1", "training-2", "training-3"
]
#: In the order a list shows them (sorted).
TEMPLATE_NAMES: Final[tuple[TemplateName, ...]] = (
    "adaptive-demo",
    "quick-demo",
    "training-1",
    "training-2",
    "training-3",
)
