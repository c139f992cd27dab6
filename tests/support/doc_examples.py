"""Read the examples out of the project's Markdown, so tests can hold them to the code.

The data dictionary is generated and compared whole (tests/backend); the other
documents are written by hand, and their examples (command lines, JSON
messages, wire bytes) are what a reader copies. These helpers pull them out;
the tests in tests/{training,gateway,backend}/test_doc_examples.py check each
against the parser or schema that would receive it.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import re
import shlex
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = [
    "ROOT",
    "Command",
    "argparse_error",
    "commands",
    "fenced_blocks",
    "inline_json_objects",
    "markdown_files",
    "read_doc",
]

ROOT = Path(__file__).resolve().parents[2]


def markdown_files() -> list[Path]:
    """Every hand-written document a reader would copy a command from."""
    files = [ROOT / "README.md", ROOT / "CONTRIBUTING.md", ROOT / "frontend" / "README.md"]
    files += sorted((ROOT / "docs").glob("*.md"))
    return [f for f in files if f.exists()]


def read_doc(name: str) -> str:
    return (ROOT / name).read_text(encoding="utf-8")


def fenced_blocks(text: str, *langs: str) -> list[str]:
    """Bodies of ```lang fenced blocks (all fenced blocks when no lang is given)."""
    out = []
    for lang, body in re.findall(r"^```([\w-]*)\n(.*?)^```", text, re.S | re.M):
        if not langs or lang in langs:
            out.append(body)
    return out


def inline_json_objects(text: str) -> list[dict[str, Any]]:
    """Inline code spans that are whole JSON objects (e.g. `{"type": "ping"}`)."""
    out = []
    for span in re.findall(r"`(\{[^`]*\})`", text):
        try:
            value = json.loads(span)
        except ValueError:
            continue  # a sketch such as {"task_id", "sha256"} or one with [...]
        if isinstance(value, dict):
            out.append(value)
    return out


@dataclass(frozen=True)
class Command:
    """One `python -m MODULE ARGS` line of a document."""

    source: str  # "README.md:68", for the failure message
    module: str
    args: list[str]

    def __str__(self) -> str:
        return f"{self.source}: python -m {self.module} {shlex.join(self.args)}"


_PYTHON_M = re.compile(r"(?:^|[\s/])python3? -m ([\w.]+)(.*)$")


def _logical_lines(body: str) -> Iterator[tuple[int, str]]:
    """Lines of a shell block with `\\` continuations joined and comments dropped."""
    pending = ""
    start = 0
    for n, raw in enumerate(body.splitlines()):
        line = raw.split(" #", 1)[0].rstrip() if not raw.lstrip().startswith("#") else ""
        if not pending:
            start = n
        if line.endswith("\\"):
            pending += line[:-1] + " "
            continue
        yield start, pending + line
        pending = ""
    if pending:
        yield start, pending


def commands(path: Path) -> list[Command]:
    """Every `python -m` command line in the shell blocks of one document.

    A usage synopsis (`[--seed N]`, `{a,b}`, `free|coupled`) is not a command
    and is left out; so is a block in another language.
    """
    text = path.read_text(encoding="utf-8")
    found = []
    for match in re.finditer(r"^```([\w-]*)\n(.*?)^```", text, re.S | re.M):
        lang, body = match.group(1), match.group(2)
        if lang not in ("", "sh", "bash", "shell", "console"):
            continue
        first_line = text.count("\n", 0, match.start()) + 2
        for n, line in _logical_lines(body):
            for part in re.split(r"\s(?:&&|\|\||;)\s", line):
                m = _PYTHON_M.search(part)
                if not m or re.search(r"\[--|[{}|]", m.group(2)):
                    continue
                found.append(_command(path, first_line + n, m.group(1), m.group(2)))
    # Inline spans written to be copied whole (CONTRIBUTING.md's table, for one).
    for match in re.finditer(r"`\.venv/bin/python -m ([\w.]+)([^`]*)`", text):
        if re.search(r"\[--|[{}|]", match.group(2)):
            continue
        line_no = text.count("\n", 0, match.start()) + 1
        found.append(_command(path, line_no, match.group(1), match.group(2).split(" && ")[0]))
    return found


def _command(path: Path, line_no: int, module: str, rest: str) -> Command:
    # A shell substitution such as $(date +%F) stands for one word.
    words = shlex.split(re.sub(r"\$\([^)]*\)", "X", rest))
    return Command(f"{path.relative_to(ROOT)}:{line_no}", module, words)


def argparse_error(parser: argparse.ArgumentParser, args: list[str]) -> str | None:
    """What argparse says about ``args`` (None: they parse; --help counts as parsing)."""
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            parser.parse_args(args)
    except SystemExit as exc:
        if exc.code not in (0, None):
            return err.getvalue().strip().splitlines()[-1] if err.getvalue() else str(exc)
    return None
