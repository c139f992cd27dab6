"""Which user role may send which websocket command (docs/websocket-protocol.md §4.5).

The principle: whatever makes the rig *safer* or only asks for information is
open to every logged-in viewer (a subject must always be able to stop the rig
in front of them); whatever makes it *move*, changes how it moves, or clears a
latched fault needs a therapist (or an admin). The simulator's limb controls
are open to subjects too: they drive a virtual arm, not a motor.

Roles come from the ticket the backend issued (claim ``role``). Development
mode has no tickets (loopback only): every command is allowed there.
"""

from __future__ import annotations

from typing import Final

__all__ = ["OPEN_COMMANDS", "STAFF_COMMANDS", "STAFF_ROLES", "role_may_send"]

STAFF_ROLES: Final = frozenset({"therapist", "admin"})

#: Open to any valid ticket, whatever its role (even none: never lock out a stop).
OPEN_COMMANDS: Final = frozenset({
    "estop",
    "ping",
    "pause",  # frees the handles
    "stop",  # ends the protocol, handles free
    "limb_input",  # the simulated arm only
    "set_driver",  # the simulated arm only
})
#: Therapist or admin: these make the rig move, change how, or clear a fault.
STAFF_COMMANDS: Final = frozenset({"start_protocol", "resume", "reset", "set_mode"})


def role_may_send(role: object, command: str) -> bool:
    """True when a ticket with this ``role`` claim may send ``command``.

    A command in neither list is refused to everyone, so a new command is
    closed until someone decides who may send it.
    """
    if command in OPEN_COMMANDS:
        return True
    return command in STAFF_COMMANDS and role in STAFF_ROLES
