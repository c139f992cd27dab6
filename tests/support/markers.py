"""What a test needs besides the CPU, as markers, so a run can leave the slow parts out.

``make test-fast`` runs ``-m "not processes and not pty and not browser and not
postgres and not database and not slow"``: the pure cores (training, codecs,
message contracts, control and simulation, request validation). The markers are
given at collection from what a test uses, so a new test gets them without anyone
remembering to:

* ``browser``: a Playwright fixture (``page``, ``browser``), or a module in tests/e2e;
* ``postgres``: the PostgreSQL ``database_url`` parameter, or a module that makes
  its own PostgreSQL database;
* ``processes``: a module that starts child processes (``subprocess``,
  ``multiprocessing``, run.sh, the emulator, a ``GatewayApp`` with its websocket
  process, a gateway from tests/e2e);
* ``pty``: a module that opens a pseudo-terminal (the emulator, ``os.openpty``);
* ``database``: a migrated database (the ``database_url`` fixture, SQLite or
  PostgreSQL, or a module that migrates one of its own).

``slow`` stays hand-applied (long simulations).

The module rules read the module's source, so they over-mark rather than miss.
Under ``DUET_TEST_FAST=1`` (set by ``make test-fast``) :func:`guard` fails an
unmarked test that starts a process or opens a pty anyway, naming the marker to
add, so the fast selection stays honest.
"""

from __future__ import annotations

import inspect
import multiprocessing.process
import os
import re
import subprocess
from collections.abc import Callable
from functools import cache
from types import ModuleType
from typing import Any

import pytest

MARKERS = {
    "processes": "starts child processes (servers, the emulator, run.sh, the websocket process)",
    "pty": "opens a pseudo-terminal (the serial emulator)",
    "browser": "needs Chromium",
    "postgres": "needs the PostgreSQL server",
    "database": "needs a migrated database (SQLite or PostgreSQL)",
}
FAST_EXPRESSION = " and ".join(f"not {name}" for name in (*MARKERS, "slow"))

_PROCESSES = re.compile(
    r"\bsubprocess\b|multiprocessing|create_subprocess_|\bPopen\b|EmulatorProcess|"
    r"\bGatewayApp\b|StreamProcess|start_gateway|gateway_factory|live_stack|run\.sh|"
    r"sys\.executable"
)
_PTY = re.compile(r"openpty|EmulatorProcess|PtyPort|emulator\.shell")
_POSTGRES = re.compile(r"create_postgres_database|postgres_available|POSTGRES_ADMIN_URL")
_DATABASE = re.compile(r"\bupgrade\(|sqlite:///|create_db_engine")
_BROWSER_FIXTURES = {"page", "browser", "new_page"}


@cache
def _source(module: ModuleType) -> str:
    try:
        return inspect.getsource(module)
    except (OSError, TypeError):
        return ""


def markers_for(item: pytest.Item) -> set[str]:
    names = set(getattr(item, "fixturenames", ()))
    found: set[str] = set()
    module = getattr(item, "module", None)
    source = _source(module) if module is not None else ""
    if names & _BROWSER_FIXTURES or "/tests/e2e/" in str(item.path):
        found.add("browser")
    callspec = getattr(item, "callspec", None)
    if (callspec is not None and callspec.params.get("database_url") == "postgresql") or (
        _POSTGRES.search(source)
    ):
        found.add("postgres")
    if _PROCESSES.search(source):
        found.add("processes")
    if _PTY.search(source):
        found.add("pty")
    if "database_url" in names or "postgres" in found or _DATABASE.search(source):
        found.add("database")
    return found


def apply(items: list[pytest.Item]) -> None:
    for item in items:
        for name in sorted(markers_for(item) - {m.name for m in item.iter_markers()}):
            item.add_marker(getattr(pytest.mark, name))


def guard(item: pytest.Item, monkeypatch: pytest.MonkeyPatch) -> None:
    """Fail an unmarked test that starts a process or opens a pty (fast runs only)."""
    marked = {m.name for m in item.iter_markers()}

    def refuse(marker: str, what: str, original: Callable[..., Any]) -> Callable[..., Any]:
        def call(*args: Any, **kwargs: Any) -> Any:
            if marker not in marked:
                pytest.fail(
                    f"{item.nodeid} {what} but is not marked {marker!r}: add "
                    f"pytest.mark.{marker} (or a rule in tests/support/markers.py)",
                    pytrace=False,
                )
            return original(*args, **kwargs)

        return call

    monkeypatch.setattr(
        subprocess.Popen,
        "__init__",
        refuse("processes", "starts a subprocess", subprocess.Popen.__init__),
    )
    monkeypatch.setattr(
        multiprocessing.process.BaseProcess,
        "start",
        refuse(
            "processes",
            "starts a multiprocessing process",
            multiprocessing.process.BaseProcess.start,
        ),
    )
    monkeypatch.setattr(os, "fork", refuse("processes", "forks", os.fork))
    monkeypatch.setattr(os, "openpty", refuse("pty", "opens a pty", os.openpty))


def guarding() -> bool:
    return os.environ.get("DUET_TEST_FAST", "") == "1"


__all__ = ["FAST_EXPRESSION", "MARKERS", "apply", "guard", "guarding", "markers_for"]
