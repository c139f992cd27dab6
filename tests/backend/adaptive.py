"""Adaptive uploads for backend tests: a protocol with an adaptive phase, and task bodies
carrying the difficulty they ran at and a real adaptation step (training.adaptation.adapt)."""

from __future__ import annotations

import math
from typing import Any

from fastapi.testclient import TestClient

from tests.backend.recordings import QUICK_TASK, make_task_body
from training.adaptation import (
    AdaptationConfig,
    AdaptivePhase,
    AdjustmentRecord,
    Difficulty,
    DifficultyBounds,
    IndicatorInputs,
    adapt,
    apply_difficulty,
)
from training.protocol import get_template

BOUNDS = DifficultyBounds(
    band_width_min_deg=2.0,
    band_width_max_deg=8.0,
    speed_min_dps=4.0,
    speed_max_dps=12.0,
    peak_scale_min=0.5,
    peak_scale_max=1.2,
)
CONFIG = AdaptationConfig()
START = Difficulty(band_width_deg=4.0, speed_dps=8.0, peak_scale=1.0)


def adaptive_protocol(name: str = "adaptive-demo") -> dict[str, Any]:
    """quick-demo with its one phase ('demo') adaptive within BOUNDS."""
    spec = get_template("quick-demo").model_dump(mode="json")
    spec["name"] = name
    spec["phases"][0]["adaptive"] = AdaptivePhase(bounds=BOUNDS, config=CONFIG).model_dump(
        mode="json"
    )
    return spec


def schedule_adaptive(
    client: TestClient, headers: dict[str, str], subject_id: int, rig_id: int
) -> dict[str, Any]:
    created = client.post(
        "/api/v1/sessions",
        json={"subject_id": subject_id, "rig_id": rig_id, "protocol": adaptive_protocol()},
        headers=headers,
    )
    assert created.status_code == 201, created.text
    return created.json()


def step(before: Difficulty, *, band_error_deg: float, score: float) -> AdjustmentRecord:
    """A real adaptation step from a task's band error (deg) and score, as the gateway's."""
    inputs = IndicatorInputs(
        band_error_rad=math.radians(band_error_deg),
        velocity_error_rad_s=math.radians(2.0),
        score=score,
    )
    return adapt(inputs, before, CONFIG, BOUNDS)


def adaptive_body(
    session_id: str,
    before: Difficulty,
    *,
    task_index: int = 0,
    band_error_deg: float = 0.1,
    score: float = 95.0,
    with_step: bool = True,
    record: dict[str, Any] | None = None,
    **kwargs: Any,
) -> tuple[str, bytes, AdjustmentRecord]:
    """A task run at ``before`` (d, v and the scaled peaks) with its step; ``record``
    replaces the uploaded record's JSON (a faulty gateway)."""
    params = apply_difficulty(QUICK_TASK, before).task
    adjustment = step(before, band_error_deg=band_error_deg, score=score)
    meta: dict[str, Any] = {"difficulty": before.model_dump(mode="json")}
    if with_step:
        meta["adjustment"] = record if record is not None else adjustment.model_dump(mode="json")
    task_id, body = make_task_body(
        session_id, params=params, task_index=task_index, **{**meta, **kwargs}
    )
    return task_id, body, adjustment
