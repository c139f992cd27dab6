"""The committed front-end files generated from the contracts are what the
contracts produce now: the websocket JSON Schemas, the TypeScript types made from
them, and the example messages the front-end tests start from.

The TypeScript check runs the real generator (scripts/generate-ws.mjs, the one
``make openapi`` runs) on the schemas into a temporary folder and compares, so it
catches a changed model, a hand edit of the output and a changed generator alike.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from contracts.__main__ import fixtures_module, schema_text

ROOT = Path(__file__).resolve().parents[2]
FRONTEND = ROOT / "frontend"
GENERATED = FRONTEND / "src" / "live" / "generated"
REGENERATE = "run `make openapi` and commit the result"


def test_committed_websocket_schema_is_current() -> None:
    committed = (FRONTEND / "ws-schema.json").read_text(encoding="utf-8")
    assert committed == schema_text(), f"frontend/ws-schema.json is stale: {REGENERATE}"


def test_committed_fixtures_are_current() -> None:
    committed = (GENERATED / "fixtures.ts").read_text(encoding="utf-8")
    assert committed == fixtures_module(), f"generated/fixtures.ts is stale: {REGENERATE}"


def test_committed_typescript_is_what_the_schema_generates(tmp_path: Path) -> None:
    node = shutil.which("node")
    assert node is not None, "node is not on PATH: the front end's toolchain is required"
    assert (FRONTEND / "node_modules" / "json-schema-to-typescript").is_dir(), (
        "frontend/node_modules lacks json-schema-to-typescript: run `make setup` first"
    )
    schema = tmp_path / "ws-schema.json"
    schema.write_text(schema_text(), encoding="utf-8")
    out = tmp_path / "generated"
    subprocess.run(
        [node, "scripts/generate-ws.mjs", str(schema), str(out)],
        cwd=FRONTEND,
        check=True,
        timeout=120,
        capture_output=True,
    )
    for name in ("messages.ts", "constants.ts"):
        fresh = (out / name).read_text(encoding="utf-8")
        committed = (GENERATED / name).read_text(encoding="utf-8")
        assert committed == fresh, f"generated/{name} is stale: {REGENERATE}"


@pytest.mark.parametrize("name", ["messages.ts", "constants.ts", "fixtures.ts"])
def test_generated_files_say_so(name: str) -> None:
    head = (GENERATED / name).read_text(encoding="utf-8").splitlines()[0]
    assert head.startswith("// Generated"), f"{name} must open with its origin"
