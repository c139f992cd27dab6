"""Which ticket may send which websocket command (docs/websocket-protocol.md §4.5).

The principle: staff (therapist, admin) run the rig. Anyone else with a ticket
(a subject-role login, or a ticket without a known role) may do what makes the
rig *safer* or only asks for information, and nothing that makes it move,
changes how it moves, or interrupts a therapist's session:

* always: ``estop``, ``stop`` (a subject must always be able to stop the rig in
  front of them), ``ping``, ``renew``;
* their own session only: ``limb_input`` / ``set_driver`` (the simulator's
  limb), when the session running on this gateway is the one their ticket
  names (claim ``session``, issued for the user's linked subject);
* never: ``pause``, ``resume``, ``start_protocol``, ``set_mode``, ``reset``, the
  range-of-motion check (``rom_check_start``, ``rom_check_capture``, ``rom_check_cancel``).

Roles and bindings come from the ticket the backend issued. Development mode
has no tickets (loopback only): every command is allowed there.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any, Final

from contracts.tickets import STAFF_ROLES

__all__ = [
    "ALWAYS_COMMANDS",
    "OWN_SESSION_COMMANDS",
    "PERMISSIONS",
    "STAFF_COMMANDS",
    "STAFF_ROLES",
    "Permission",
    "refusal",
    "role_may_send",
]


class Permission(enum.StrEnum):
    """Who may send a command (ticket holders; development mode has no tickets)."""

    #: Any valid ticket, whatever its role (even none: never lock out a stop).
    ALWAYS = "always"
    #: A subject during their own running session (the simulator's limb); staff always.
    OWN_SESSION = "own_session"
    #: Therapist or admin: these make the rig move, change how, interrupt a session,
    #: or clear a fault.
    STAFF = "staff"


#: Every websocket command and its permission: the one table the gateway's command
#: table (gateway/commands.py) and the websocket process both read.
PERMISSIONS: Final[Mapping[str, Permission]] = MappingProxyType(
    {
        "estop": Permission.ALWAYS,
        "stop": Permission.ALWAYS,
        "ping": Permission.ALWAYS,
        "renew": Permission.ALWAYS,
        "limb_input": Permission.OWN_SESSION,
        "set_driver": Permission.OWN_SESSION,
        "start_protocol": Permission.STAFF,
        "pause": Permission.STAFF,
        "resume": Permission.STAFF,
        "reset": Permission.STAFF,
        "set_mode": Permission.STAFF,
        # A range-of-motion check is the therapist's assessment: staff only.
        "rom_check_start": Permission.STAFF,
        "rom_check_capture": Permission.STAFF,
        "rom_check_cancel": Permission.STAFF,
    }
)


def _having(permission: Permission) -> frozenset[str]:
    return frozenset(c for c, p in PERMISSIONS.items() if p is permission)


ALWAYS_COMMANDS: Final = _having(Permission.ALWAYS)
OWN_SESSION_COMMANDS: Final = _having(Permission.OWN_SESSION)
STAFF_COMMANDS: Final = _having(Permission.STAFF)


def refusal(claims: Mapping[str, Any], command: str, running_session: str | None) -> str | None:
    """Why a ticket with these ``claims`` may not send ``command`` now (None: it may).

    ``running_session`` is the id of the backend session this gateway is running
    (None: none, or a run not recorded). The reason is written for the person
    holding the ticket: plain words for a subject.
    """
    role = claims.get("role")
    # A command in no row is closed to everyone but staff until someone decides.
    permission = PERMISSIONS.get(command, Permission.STAFF)
    if permission is Permission.ALWAYS or role in STAFF_ROLES:
        return None
    shown = role if isinstance(role, str) else "none"
    if permission is Permission.OWN_SESSION:
        own = claims.get("session")
        if role == "subject" and isinstance(own, str) and own and own == running_session:
            return None
        if role == "subject":
            return "You can move the arm here only during your own training session."
        return f"{command} needs a therapist or admin login (this login's role: {shown})"
    if role == "subject":
        return (
            f"{command} is for your therapist. You can always stop the rig "
            f"(this login's role: subject)."
        )
    # STAFF_COMMANDS, and any command in no list (closed until someone decides).
    return f"{command} needs a therapist or admin login (this login's role: {shown})"


def role_may_send(role: object, command: str) -> bool:
    """True when a ticket with this ``role`` (and no session binding) may send ``command``."""
    return refusal({"role": role}, command, None) is None
