"""The command table (gateway/commands.py): one row per websocket command, with its permission."""

from __future__ import annotations

from typing import get_args

from contracts.ws import ClientMessage
from gateway.commands import COMMANDS
from gateway.stream.permissions import PERMISSIONS, Permission


def _client_types() -> dict[str, type]:
    union = get_args(ClientMessage)[0]
    return {get_args(m.model_fields["type"].annotation)[0]: m for m in get_args(union)}


def test_every_command_but_renew_has_a_row_for_its_own_message() -> None:
    types = _client_types()
    assert set(COMMANDS) == set(types) - {"renew"}  # renew: the websocket server's own
    for name, row in COMMANDS.items():
        assert row.type == name and row.message is types[name]


def test_the_rows_keep_the_ticket_rules() -> None:
    # docs/websocket-protocol.md §4.5: a subject may always stop; drive the limb in
    # their own session only; everything else is for staff.
    assert set(PERMISSIONS) == set(_client_types())
    by_permission = {
        p: {n for n, row in COMMANDS.items() if row.permission is p} for p in Permission
    }
    assert by_permission == {
        Permission.ALWAYS: {"estop", "stop", "ping"},
        Permission.OWN_SESSION: {"limb_input", "set_driver"},
        Permission.STAFF: {
            "start_protocol",
            "pause",
            "resume",
            "reset",
            "set_mode",
            "rom_check_start",
            "rom_check_capture",
            "rom_check_cancel",
        },
    }
    assert PERMISSIONS["renew"] is Permission.ALWAYS
