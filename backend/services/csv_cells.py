"""Every CSV the backend writes goes through here: one rule against formula injection.

A spreadsheet opening a CSV runs a text cell that starts with ``=``, ``+``, ``-`` or ``@``
(or a tab or carriage return before one) as a formula: a fault reason
``=HYPERLINK("http://…","click")`` or a group label ``@SUM(1)`` would become live in
the researcher's sheet. As OWASP recommends ("CSV Injection"), such a text cell is
written with a single quote in front (``'=HYPERLINK(…)``); the spreadsheet shows it as
text, and the original is the cell without its first character.

Only text is neutralised. Numbers (int, float, numpy numbers; ``bool`` as True/False)
are written as numbers, so a negative value such as ``-1.5`` stays a number; a missing
value (None) is an empty field. Fields that hold the separator, quotes, a line feed or a
carriage return are quoted, so a cell cannot spill into the next cell or row.
"""

from __future__ import annotations

import csv
import io
import itertools
import numbers
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

__all__ = ["FORMULA_PREFIXES", "csv_cell", "csv_row", "csv_text", "dict_csv_text"]

#: First characters that make a spreadsheet read a text cell as a formula (OWASP).
FORMULA_PREFIXES = ("=", "+", "-", "@", "\t", "\r")


def csv_cell(value: Any) -> Any:
    """The value as it should be written in a CSV cell: numbers unchanged, None empty,
    text starting with a formula character prefixed by a single quote."""
    if value is None:
        return ""
    if isinstance(value, numbers.Number):  # bool, int, float, numpy scalars: not text
        return value
    text = str(value)
    if text.startswith(FORMULA_PREFIXES):
        return "'" + text
    return text


def csv_row(values: Iterable[Any]) -> list[Any]:
    return [csv_cell(v) for v in values]


def csv_text(header: Sequence[str], rows: Iterable[Iterable[Any]]) -> str:
    """A header row and data rows as CSV text (``\\n`` line ends), every cell through
    ``csv_cell``.

    The csv module quotes a field holding a character of its line terminator; with ``\\n``
    alone a bare carriage return inside a text cell would go out unquoted, and a
    spreadsheet would start a new row there (``x\\r=1+1`` a formula in the next row's
    first cell). So each row is written with ``\\r\\n`` (CR and LF both force quotes) and
    its terminator replaced by ``\\n``: embedded line breaks stay inside quotes."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\r\n")
    lines = []
    for row in itertools.chain([header], rows):
        writer.writerow(csv_row(row))
        lines.append(buffer.getvalue()[:-2] + "\n")
        buffer.seek(0)
        buffer.truncate()
    return "".join(lines)


def dict_csv_text(header: Sequence[str], rows: Iterable[Mapping[str, Any]]) -> str:
    """Rows given as mappings (a key missing from a row is an empty field), in header order."""
    return csv_text(header, ([row.get(name) for name in header] for row in rows))
