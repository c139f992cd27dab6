"""The documents' `python -m training` lines parse with its CLI; every `python -m`
module a document names is one whose examples some test checks."""

from __future__ import annotations

import pytest

from tests.support.doc_examples import Command, argparse_error, commands, markdown_files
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
