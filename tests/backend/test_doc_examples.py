"""The backend's documented examples hold against the code that reads them.

- docs/upload-protocol.md: the heartbeat example is a valid heartbeat body, and
  the `duet.task` table lists exactly the metadata fields the backend reads;
- README.md, CONTRIBUTING.md, docs/: every `python -m backend` line parses with
  the backend's argparse parser.
"""

from __future__ import annotations

import json
import re

import pytest
from pydantic import ValidationError

from backend.cli import build_parser
from backend.schemas.sessions import HeartbeatIn
from backend.services.ingest import TaskMetadata
from tests.support.doc_examples import (
    Command,
    argparse_error,
    commands,
    fenced_blocks,
    markdown_files,
    read_doc,
)

UPLOAD_DOC = read_doc("docs/upload-protocol.md")


def _section(title: str) -> str:
    return UPLOAD_DOC.split(f"## {title}", 1)[1].split("\n## ", 1)[0]


def test_heartbeat_example_is_a_valid_heartbeat() -> None:
    blocks = fenced_blocks(_section("Heartbeat and session hand-over (pull)"), "json")
    assert blocks, "the heartbeat example is gone"
    body = HeartbeatIn.model_validate_json(blocks[0])
    assert body.rejected and body.rejected_count == len(body.rejected)
    # The check has teeth: the same example with a wrong type is refused.
    broken = json.loads(blocks[0]) | {"outbox_count": "0"}
    with pytest.raises(ValidationError):
        HeartbeatIn.model_validate(broken)


def test_task_metadata_table_lists_the_fields_the_backend_reads() -> None:
    section = _section("Task upload")
    table = section.split("holds JSON:", 1)[1].split("\n\n", 2)[1]
    documented = set()
    for first_cell in re.findall(r"^\| ([^|]+) \|", table, re.M):
        if first_cell.strip() in ("key", "---"):
            continue
        documented |= {k.strip() for k in first_cell.split(",")}
    assert documented == set(TaskMetadata.model_fields)


BACKEND_COMMANDS = [c for f in markdown_files() for c in commands(f) if c.module == "backend"]


def test_backend_command_examples_are_found() -> None:
    assert len(BACKEND_COMMANDS) >= 20


@pytest.mark.parametrize("cmd", BACKEND_COMMANDS, ids=str)
def test_backend_command_examples_parse(cmd: Command) -> None:
    error = argparse_error(build_parser(), cmd.args)
    assert error is None, f"{cmd}: {error}"


def test_a_wrong_backend_command_would_fail() -> None:
    assert argparse_error(build_parser(), ["user", "add"]) is not None
