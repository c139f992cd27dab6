"""The gateway documents' examples hold against the code that reads them.

- docs/websocket-protocol.md: every JSON example, fenced or inline, parses
  with the message schema, and every message type has one;
- docs/serial-protocol.md §9: the table's payload and wire bytes are what the
  codec encodes for the frame in its first column;
- README.md, CONTRIBUTING.md, docs/: every `python -m gateway…` line parses
  with that command's own argparse parser.
"""

from __future__ import annotations

import json
import re
import typing

import pytest

import gateway.emulator.__main__ as emulator_main
from contracts.ws import (
    ClientMessage,
    ProtocolError,
    ServerMessage,
    parse_client_message,
    parse_server_message,
)
from gateway import cli, probe, supervise
from gateway.rig.base import StatusBits
from gateway.rig.serial import codec
from tests.support.doc_examples import (
    Command,
    argparse_error,
    commands,
    fenced_blocks,
    inline_json_objects,
    markdown_files,
    read_doc,
)

WS_DOC = read_doc("docs/websocket-protocol.md")


def _types(union: object) -> set[str]:
    """The `type` literals of a discriminated message union."""
    members = typing.get_args(typing.get_args(union)[0])
    return {typing.get_args(m.model_fields["type"].annotation)[0] for m in members}


SERVER_TYPES = _types(ServerMessage)
CLIENT_TYPES = _types(ClientMessage)


def _ws_examples() -> list[dict[str, object]]:
    examples: list[dict[str, object]] = []
    for block in fenced_blocks(WS_DOC, "json"):
        try:
            examples.append(json.loads(block))
        except ValueError:  # the client examples: one object per line
            examples += [json.loads(line) for line in block.strip().splitlines()]
    examples += [e for e in inline_json_objects(WS_DOC) if "type" in e]
    return examples


WS_EXAMPLES = _ws_examples()


@pytest.mark.parametrize("example", WS_EXAMPLES, ids=lambda e: str(e.get("type")))
def test_websocket_examples_parse(example: dict[str, object]) -> None:
    text = json.dumps(example)
    if example["type"] in CLIENT_TYPES:
        parse_client_message(text)
    else:
        assert example["type"] in SERVER_TYPES, f"no such message type: {example['type']}"
        parse_server_message(text)


def test_every_message_type_has_an_example() -> None:
    shown = {e["type"] for e in WS_EXAMPLES}
    assert SERVER_TYPES - shown == set(), "server messages without a JSON example"
    assert CLIENT_TYPES - shown == set(), "client messages without a JSON example"


def test_a_broken_example_would_fail() -> None:
    # The check above is only worth something if the parser refuses what the schema does.
    with pytest.raises(ProtocolError):
        parse_client_message('{"type":"reset","confirm":"yes"}')


# ----------------------------------------------------------------- serial §9
def _serial_rows() -> list[tuple[str, str, str]]:
    section = read_doc("docs/serial-protocol.md").split("## 9. Examples", 1)[1].split("\n## ", 1)[0]
    rows = re.findall(
        r"^\| `([A-Za-z]+Frame\(.*?\))` \| `([0-9a-f ]+)` \| `([0-9a-f ]+)` \|$", section, re.M
    )
    return [(frame.replace("\\|", "|"), payload, wire) for frame, payload, wire in rows]


SERIAL_ROWS = _serial_rows()


def _frame(expr: str) -> codec.Frame:
    """Build the frame a row names: flags are CommandFlags on a command, StatusBits on a sensor."""
    cls_name = expr.split("(", 1)[0]
    if cls_name == "CommandFrame":
        flags = codec.CommandFlags
        names = {"RELAY": flags.RELAY_CLOSE, "BRIDGE": flags.BRIDGE_ENABLE}
    else:
        names = {"RELAY": StatusBits.RELAY_CLOSED, "BRIDGE": StatusBits.BRIDGE_ENABLED}
    namespace = {cls_name: getattr(codec, cls_name), **{k: int(v) for k, v in names.items()}}
    frame = eval(expr, {"__builtins__": {}}, namespace)  # the doc's own expression, no builtins
    assert isinstance(frame, tuple)
    return typing.cast(codec.Frame, frame)


def test_serial_example_table_is_found() -> None:
    assert {row[0].split("(", 1)[0] for row in SERIAL_ROWS} >= {
        "HelloFrame",
        "CommandFrame",
        "SensorFrame",
    }


@pytest.mark.parametrize(("expr", "payload", "wire"), SERIAL_ROWS, ids=lambda v: str(v)[:24])
def test_serial_examples_are_what_the_codec_encodes(expr: str, payload: str, wire: str) -> None:
    frame = _frame(expr)
    assert codec.encode_payload(frame).hex(" ") == payload
    assert codec.encode(frame).hex(" ") == wire
    decoded = codec.Decoder().feed(bytes.fromhex(wire))
    assert len(decoded) == 1 and decoded[0] == frame


# ------------------------------------------------------------- command lines
GATEWAY_COMMANDS = [
    c
    for f in markdown_files()
    for c in commands(f)
    if c.module in ("gateway", "gateway.emulator", "gateway.probe")
]


def _parse_error(cmd: Command) -> str | None:
    if cmd.module == "gateway.emulator":
        return argparse_error(emulator_main.build_parser(), cmd.args)
    if cmd.module == "gateway.probe":
        return argparse_error(probe.build_parser(), cmd.args)
    if cmd.args[:1] == ["supervise"]:  # python -m gateway supervise [OPTS] -- GATEWAY_ARGS
        rest = cmd.args[1:]
        cut = rest.index("--") if "--" in rest else len(rest)
        own, child = rest[:cut], rest[cut + 1 :]
        return argparse_error(supervise.build_parser(), own) or (
            argparse_error(cli.build_parser(), child) if child else None
        )
    return argparse_error(cli.build_parser(), cmd.args)


def test_gateway_command_examples_are_found() -> None:
    assert {c.module for c in GATEWAY_COMMANDS} == {"gateway", "gateway.emulator", "gateway.probe"}


@pytest.mark.parametrize("cmd", GATEWAY_COMMANDS, ids=str)
def test_gateway_command_examples_parse(cmd: Command) -> None:
    assert _parse_error(cmd) is None, f"{cmd}: {_parse_error(cmd)}"


def test_a_wrong_command_would_fail() -> None:
    assert argparse_error(cli.build_parser(), ["--rig", "sim", "--no-such-flag"]) is not None
