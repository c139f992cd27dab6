"""The audit trail's hash chain: pure functions over plain dicts (no database).

Each audit row carries ``prev_hash`` (the previous row's ``hash``; :data:`GENESIS`
for the first row) and ``hash``::

    hash = SHA-256( prev_hash + "\\n" + canonical JSON of the row's fields )

The canonical JSON (:func:`canonical`) covers every field in :data:`HASHED_FIELDS`,
keys sorted, no whitespace, ASCII only, timestamps as UTC ISO 8601 with microseconds.
Changing any field of any row, removing or reordering a row, changes a hash that a
later row (or the recorded chain head) no longer matches: :func:`verify` names the
first row where that happens.

What a chain alone cannot show: removing rows from the *end* (the remaining rows
still chain), or a rewrite by someone who recomputes every later hash. Both are
caught only against a head recorded elsewhere beforehand (an *anchor*: ``python -m
backend audit head``, logged at every server start and kept off the machine);
:func:`verify` checks anchors given to it.

The format is part of the stored data: changing it makes every existing row fail
verification. Do not change it; add a new version if it must ever change.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from datetime import UTC, date, datetime
from typing import Any

__all__ = [
    "GENESIS",
    "HASHED_FIELDS",
    "Anchor",
    "ChainBreak",
    "VerifyResult",
    "canonical",
    "jsonable",
    "parse_anchor",
    "row_hash",
    "verify",
]

#: ``prev_hash`` of the first row.
GENESIS = "0" * 64

#: The fields a row's hash covers (``hash`` itself excluded; ``prev_hash`` included).
HASHED_FIELDS = (
    "id",
    "at",
    "user_id",
    "actor_email",
    "actor_role",
    "address",
    "action",
    "entity",
    "entity_id",
    "detail",
    "prev_hash",
)


def _timestamp(value: datetime) -> str:
    if value.tzinfo is None:  # SQLite hands back naive UTC text
        value = value.replace(tzinfo=UTC)
    return value.astimezone(UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def jsonable(value: Any) -> Any:
    """``value`` as plain JSON data, the same before storing and after reading back:
    datetimes and dates as ISO text, tuples and sets as lists, non-finite floats as
    text, mapping keys as text. Stored details go through this first, so the hash
    computed on insert is the hash computed on the row read back."""
    if value is None or isinstance(value, bool | int | str):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else str(value)
    if isinstance(value, datetime):
        return _timestamp(value)
    if isinstance(value, date):
        return value.isoformat()
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple | set | frozenset):
        items = [jsonable(v) for v in value]
        return sorted(items, key=repr) if isinstance(value, set | frozenset) else items
    return str(value)


def canonical(row: Mapping[str, Any]) -> bytes:
    """The bytes a row's hash is computed over (fields of :data:`HASHED_FIELDS`)."""
    fields = {}
    for name in HASHED_FIELDS:
        value = row.get(name)
        fields[name] = _timestamp(value) if isinstance(value, datetime) else jsonable(value)
    return json.dumps(
        fields, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False
    ).encode("ascii")


def row_hash(row: Mapping[str, Any]) -> str:
    """The hash a row must carry, from its fields and its ``prev_hash``."""
    prev = str(row.get("prev_hash") or "")
    return hashlib.sha256(prev.encode("ascii") + b"\n" + canonical(row)).hexdigest()


@dataclass(frozen=True)
class Anchor:
    """A chain head recorded elsewhere: the row ``id`` must still exist with ``hash``."""

    id: int
    hash: str


def parse_anchor(text: str) -> Anchor:
    """``ID:HASH`` (as ``audit head`` prints it) → Anchor; ValueError naming the problem."""
    ident, sep, digest = text.strip().partition(":")
    if not sep or not ident.isdigit():
        raise ValueError(f"an anchor is ID:HASH (e.g. 42:ab12…), not {text!r}")
    digest = digest.lower()
    if len(digest) != 64 or any(c not in "0123456789abcdef" for c in digest):
        raise ValueError(f"the anchor's hash must be 64 hex digits, not {digest!r}")
    return Anchor(int(ident), digest)


@dataclass(frozen=True)
class ChainBreak:
    """The first row where the chain does not hold, and why."""

    row_id: int | None
    reason: str

    def line(self) -> str:
        where = "the chain" if self.row_id is None else f"row {self.row_id}"
        return f"{where}: {self.reason}"


@dataclass
class VerifyResult:
    rows: int
    head: Anchor | None
    broken: ChainBreak | None


def verify(rows: Iterable[Mapping[str, Any]], anchors: Iterable[Anchor] = ()) -> VerifyResult:
    """Walk rows in ``id`` order; the first row whose link or hash is wrong breaks it.

    A row is broken when its ``prev_hash`` is not the previous row's ``hash`` (a row
    removed or inserted before it, or the previous one rewritten along with its hash)
    or when its ``hash`` is not :func:`row_hash` of its fields (the row was edited).
    Each anchor's row must exist with the anchor's hash (rows cut off the end, or the
    chain recomputed after the anchor was taken)."""
    wanted = {a.id: a.hash for a in anchors}
    prev = GENESIS
    last_id: int | None = None
    count = 0
    head: Anchor | None = None
    for row in rows:
        count += 1
        ident = int(row["id"])
        if last_id is not None and ident <= last_id:
            return VerifyResult(count, head, ChainBreak(ident, "rows out of order"))
        if row.get("prev_hash") != prev:
            return VerifyResult(
                count,
                head,
                ChainBreak(
                    ident,
                    "its prev_hash does not match the previous row's hash "
                    "(a row before it was removed, added or rewritten)",
                ),
            )
        expected = row_hash(row)
        if row.get("hash") != expected:
            return VerifyResult(
                count, head, ChainBreak(ident, "its hash does not match its content (edited)")
            )
        if ident in wanted and wanted.pop(ident) != expected:
            return VerifyResult(
                count,
                head,
                ChainBreak(
                    ident,
                    "its hash differs from the anchor recorded for it (the chain was recomputed)",
                ),
            )
        prev, last_id = expected, ident
        head = Anchor(ident, expected)
    if wanted:
        missing = min(wanted)
        return VerifyResult(
            count,
            head,
            ChainBreak(
                missing, "an anchor names this row but it is gone (rows were removed from the end)"
            ),
        )
    return VerifyResult(count, head, None)
