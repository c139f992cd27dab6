"""The audit hash chain as pure functions over plain dicts (backend.services.audit_chain)."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta
from typing import Any

import pytest

from backend.services.audit_chain import (
    GENESIS,
    Anchor,
    canonical,
    jsonable,
    parse_anchor,
    row_hash,
    verify,
)

T0 = datetime(2026, 6, 1, 9, 0, tzinfo=UTC)


def _chain(n: int) -> list[dict[str, Any]]:
    rows, prev = [], GENESIS
    for i in range(1, n + 1):
        row: dict[str, Any] = {
            "id": i,
            "at": T0 + timedelta(seconds=i),
            "user_id": 7,
            "actor_email": "t@clinic.test",
            "actor_role": "therapist",
            "address": "10.0.0.9",
            "action": "subject.update",
            "entity": "subject",
            "entity_id": "3",
            "detail": {"changes": {"rom_left_max_deg": {"from": 90.0, "to": 110.0 + i}}},
            "prev_hash": prev,
        }
        row["hash"] = row_hash(row)
        rows.append(row)
        prev = row["hash"]
    return rows


def test_intact_chain_verifies_and_reports_its_head() -> None:
    rows = _chain(5)
    result = verify(rows)
    assert result.broken is None and result.rows == 5
    assert result.head == Anchor(5, rows[-1]["hash"])
    assert verify([]).broken is None and verify([]).head is None


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("detail", {"changes": {"rom_left_max_deg": {"from": 90.0, "to": 170.0}}}),
        ("actor_email", "someone-else@clinic.test"),
        ("at", T0 - timedelta(days=1)),
        ("action", "subject.view"),
    ],
)
def test_an_edited_row_is_named(field: str, value: Any) -> None:
    rows = _chain(5)
    rows[2][field] = value
    broken = verify(rows).broken
    assert broken is not None and broken.row_id == 3 and "edited" in broken.reason


def test_an_edit_with_its_hash_recomputed_breaks_the_next_link() -> None:
    rows = _chain(5)
    rows[1]["detail"] = None
    rows[1]["hash"] = row_hash(rows[1])
    broken = verify(rows).broken
    assert broken is not None and broken.row_id == 3 and "prev_hash" in broken.reason


def test_a_removed_row_is_found() -> None:
    rows = _chain(5)
    del rows[1]
    broken = verify(rows).broken
    assert broken is not None and broken.row_id == 3


def test_rows_cut_off_the_end_are_found_only_with_an_anchor() -> None:
    rows = _chain(5)
    anchor = verify(rows).head
    assert anchor is not None
    assert verify(rows[:3]).broken is None  # what a chain alone cannot show
    broken = verify(rows[:3], [anchor]).broken
    assert broken is not None and broken.row_id == 5 and "gone" in broken.reason
    assert verify(rows, [anchor]).broken is None


def test_a_recomputed_chain_does_not_match_its_anchor() -> None:
    rows = _chain(4)
    anchor = Anchor(4, rows[-1]["hash"])
    rows[0]["detail"] = None
    prev = GENESIS
    for row in rows:  # the whole chain recomputed after the edit
        row["prev_hash"] = prev
        row["hash"] = prev = row_hash(row)
    assert verify(rows).broken is None
    broken = verify(rows, [anchor]).broken
    assert broken is not None and broken.row_id == 4 and "anchor" in broken.reason


def test_canonical_form_is_stable_and_values_round_trip() -> None:
    row = _chain(1)[0]
    shuffled = dict(reversed(list(row.items())))
    assert canonical(row) == canonical(shuffled)
    naive = {**row, "at": row["at"].replace(tzinfo=None)}  # SQLite hands back naive UTC
    assert row_hash(naive) == row_hash(row)
    assert jsonable({"d": datetime(2026, 1, 2, tzinfo=UTC).date(), "n": float("nan")}) == {
        "d": "2026-01-02",
        "n": "nan",
    }


def test_parse_anchor() -> None:
    digest = "ab" * 32
    assert parse_anchor(f"12:{digest.upper()}") == Anchor(12, digest)
    for bad in ("12", "x:" + digest, "12:abc"):
        with pytest.raises(ValueError, match="anchor"):
            parse_anchor(bad)
