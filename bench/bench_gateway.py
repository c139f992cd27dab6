"""Tick benchmark (DESIGN §4): prints one JSON object.

Same as ``python -m gateway bench --json``; extra arguments are passed on
(e.g. ``--ticks 50000``).
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gateway.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", "--json", *sys.argv[1:]]))
