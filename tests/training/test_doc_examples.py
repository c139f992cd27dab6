"""The documents' `python -m training` lines parse with its CLI; every `python -m`
module a document names is one whose examples some test checks; every path a
document names exists."""

from __future__ import annotations

import re

import pytest

from tests.support.doc_examples import ROOT, Command, argparse_error, commands, markdown_files
from training.cli import _parser

#: Modules whose documented command lines a test_doc_examples.py parses.
CHECKED = {"training", "gateway", "gateway.emulator", "gateway.probe", "backend"}
#: Named in the docs but not ours to parse: the test runner and the fuzz harness.
NOT_CLIS = {"pytest", "tests.fuzz.run"}

ALL = [c for f in markdown_files() for c in commands(f)]


def test_docs_have_command_examples() -> None:
    assert len(ALL) >= 30  # the extractor still finds README's blocks


def test_every_documented_module_is_checked() -> None:
    unknown = sorted({c.module for c in ALL} - CHECKED - NOT_CLIS)
    assert not unknown, f"add a parser check for the documented commands of {unknown}"


@pytest.mark.parametrize("cmd", [c for c in ALL if c.module == "training"], ids=str)
def test_training_command_examples_parse(cmd: Command) -> None:
    assert argparse_error(_parser(), cmd.args) is None, str(cmd)


#: Built by `make setup`, not committed: a fresh clone has no such path yet.
BUILT = ("frontend/dist", "frontend/node_modules")
_REPO_PATH = re.compile(
    r"`((?:backend|bench|contracts|docs|frontend|gateway|migrations|scripts|tests|training)"
    r"/[\w./-]*\w)/?`"
)
_FRONTEND_PATH = re.compile(r"`(src/[\w./-]*\w)/?`")


def test_paths_the_documents_name_exist() -> None:
    """A file or folder a document points at (`gateway/rig/serial/codec.py`) is there."""
    missing = []
    for doc in markdown_files():
        text = doc.read_text(encoding="utf-8")
        for match in _REPO_PATH.finditer(text):
            path = match.group(1)
            if not path.startswith(BUILT) and not (ROOT / path).exists():
                missing.append(f"{doc.relative_to(ROOT)}: {path}")
        for match in _FRONTEND_PATH.finditer(text):  # the front end's docs say src/...
            path = match.group(1)
            if not any((base / path).exists() for base in (ROOT / "frontend", doc.parent)):
                missing.append(f"{doc.relative_to(ROOT)}: {path}")
    assert not missing, "documents point at paths that are gone:\n" + "\n".join(missing)
