"""Several sessions of one learning virtual subject, in one batch run, on a real backend
(issue 16 items 2 and 5): practice and the adaptive difficulty carry over from session
to session, the subject improves, every difficulty stays within its bounds, and every
uploaded adjustment re-computes offline to the same values."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from backend.db.migrate import upgrade
from gateway.batch import run_sessions
from tests.conftest import create_postgres_database, drop_postgres_database, require
from tests.gateway.test_batch_end_to_end import staff_headers
from tests.live_backend import seed_rig_and_session, start_backend
from training.adaptation import Difficulty, adapt, difficulty_direction
from training.adjustment import AdjustmentRecord
from training.protocol import get_template

pytestmark = pytest.mark.slow


@pytest.fixture
def postgres_db(postgres_available: str | None) -> Iterator[str]:
    require(postgres_available is None, postgres_available or "")
    url = create_postgres_database("duet_batch_sessions")
    try:
        upgrade(url)
        yield url
    finally:
        drop_postgres_database(url)


async def test_three_sessions_of_an_improving_subject_adapt_within_bounds(
    postgres_db: str, tmp_path: Path
) -> None:
    token, _ = seed_rig_and_session(postgres_db)
    backend = start_backend(postgres_db)
    try:
        result = await run_sessions(
            backend.url,
            token,
            "LIVE-1",
            "adaptive-demo",
            sessions=3,
            seed=1,
            impairment=0.8,
            outbox_dir=tmp_path / "outbox",
            echo=False,
        )
        sessions = result["sessions"]
        assert [s["outcome"] for s in sessions] == ["finished"] * 3
        assert result["outbox_left"] == 0 and all(s["rejected"] == 0 for s in sessions)
        bounds = get_template("adaptive-demo").phases[0].adaptive.bounds  # type: ignore[union-attr]

        # The subject learns across sessions: it tracks better in the last than the first.
        means = [s["mean_score"] for s in sessions]
        assert means[2] > means[0], means
        # Practice carries over: each session's subject starts with the tasks done before.
        done = [s["subject_tasks_done"] for s in sessions]
        assert done[0] < done[1] < done[2]

        reached = [Difficulty.model_validate(s["reached_difficulty"]["adaptive"]) for s in sessions]
        for k, s in enumerate(sessions):
            assert reached[k].within(bounds)
            if k > 0:
                # Session k starts where session k−1 got to.
                start = Difficulty.model_validate(s["start_difficulty"]["adaptive"])
                assert start == reached[k - 1]
            scored = [t for t in s["tasks"] if t["kind"] == "task"]
            first = Difficulty.model_validate(scored[0]["difficulty"])
            last = Difficulty.model_validate(scored[-1]["difficulty"])
            assert last == first  # SPEC §5: the last task repeats the first's difficulty
            for task in s["tasks"]:
                assert Difficulty.model_validate(task["difficulty"]).within(bounds)
                raw = task["adjustment"]
                if raw is None:
                    continue
                rec = AdjustmentRecord.model_validate(raw)
                assert rec.after.within(rec.bounds)
                # Offline, from the recorded inputs, config, bounds and before: the same step.
                again = adapt(rec.inputs, rec.before, rec.config, rec.bounds)
                assert again.delta_k == rec.delta_k and again.after == rec.after
                assert again.clipped_at == rec.clipped_at

        # As the subject improves, the difficulty it reaches rises: harder in the last
        # session than in the first (narrower band, faster, larger peaks).
        assert difficulty_direction(reached[0], reached[2]) == "harder", reached

        # What the backend stored is what ran: the tasks of every session are there.
        headers = staff_headers(backend.url)
        for s in sessions:
            stored = httpx.get(
                f"{backend.url}/api/v1/sessions/{s['session_id']}", headers=headers
            ).json()
            ids = {t["id"] for phase in stored["phases"] for t in phase["tasks"]}
            assert ids == {t["task_id"] for t in s["tasks"]}
            assert stored["status"] == "completed"
    finally:
        backend.stop()
