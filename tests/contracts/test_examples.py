"""The example messages the front-end tests are built from are valid messages,
and there is one for every message type in both directions."""

from __future__ import annotations

import json
from typing import get_args

import pytest

from contracts.examples import client_examples, server_examples
from contracts.ws import (
    ClientMessage,
    ServerMessage,
    encode_message,
    parse_client_message,
    parse_server_message,
)


def _tags(union: object) -> set[str]:
    members = get_args(get_args(union)[0])
    return {m.model_fields["type"].annotation.__args__[0] for m in members}


@pytest.mark.parametrize(("name", "message"), sorted(server_examples().items()))
def test_server_example_survives_the_wire(name: str, message: object) -> None:
    text = encode_message(message)  # type: ignore[arg-type]
    assert parse_server_message(text) == message


@pytest.mark.parametrize(("name", "message"), sorted(client_examples().items()))
def test_client_example_is_accepted_as_a_browser_sends_it(name: str, message: object) -> None:
    sent = json.dumps(message.model_dump(mode="json", exclude_unset=True))  # type: ignore[attr-defined]
    assert parse_client_message(sent) == message


def test_every_message_type_has_an_example() -> None:
    assert {m.type for m in server_examples().values()} == _tags(ServerMessage)  # type: ignore[attr-defined]
    assert {m.type for m in client_examples().values()} == _tags(ClientMessage)  # type: ignore[attr-defined]
