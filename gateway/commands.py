"""The gateway's command table: websocket command type → handler, with its permission.

Every command a browser sends (docs/websocket-protocol.md §4) has one row here:
the message it parses to, the handler that carries it out on the asyncio
thread, and who may send it (:data:`gateway.stream.permissions.PERMISSIONS`,
the table the websocket process checks ``limb_input`` by too). A handler
refuses with :class:`ProtocolError`; the tick thread only ever sees
``engine.submit`` / ``engine.estop``, so every command reaches the rig through
the safety supervisor.

``renew`` has no row: the websocket server answers it itself.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Awaitable, Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, get_args

from pydantic import BaseModel

from contracts.ws import (
    ClientMessage,
    EstopCommand,
    EventMessage,
    LimbInputCommand,
    PauseCommand,
    PingCommand,
    PongMessage,
    ProtocolError,
    ResetCommand,
    ResumeCommand,
    RomCheckCancelCommand,
    RomCheckCaptureCommand,
    RomCheckStartCommand,
    SetDriverCommand,
    SetModeCommand,
    StartProtocolCommand,
    StopCommand,
)
from gateway.engine import Reset
from gateway.stream.permissions import PERMISSIONS, Permission, refusal
from gateway.stream.server import ClientInfo

if TYPE_CHECKING:
    from gateway.app import GatewayApp

__all__ = ["COMMANDS", "Command", "dispatch"]

log = logging.getLogger("gateway.app")

Handler = Callable[["GatewayApp", ClientInfo, Any], Awaitable[BaseModel | None]]


@dataclass(frozen=True)
class Command:
    """One row: the message class and what carries it out."""

    message: type[BaseModel]
    handler: Handler

    @property
    def type(self) -> str:
        (literal,) = get_args(self.message.model_fields["type"].annotation)
        return str(literal)

    @property
    def permission(self) -> Permission:
        return PERMISSIONS[self.type]


async def dispatch(app: GatewayApp, client: ClientInfo, msg: ClientMessage) -> BaseModel | None:
    """Carry out ``msg`` from ``client``: its permission first (ticket holders), then its row."""
    if client.auth.mode == "token":
        refused = refusal(client.auth.claims, msg.type, app.sessions.session_id)
        if refused is not None:
            raise ProtocolError(refused, None, msg.type)
    row = COMMANDS.get(msg.type)
    if row is None:  # pragma: no cover - the schema admits no other type
        raise ProtocolError("unsupported message", "type")
    return await row.handler(app, client, msg)


def _now(app: GatewayApp) -> float:
    return app.engine.ticks * app.engine.dt_s


def _require_running(app: GatewayApp, command: str) -> None:
    if not app.runner.running:
        raise ProtocolError("no protocol is running", None, command)


async def _estop(app: GatewayApp, client: ClientInfo, msg: EstopCommand) -> None:
    # Straight to the supervisor (not the queue): it trips this tick.
    app.engine.estop(f"ui {msg.source}")
    log.warning("e-stop from %s (%s)", client.peer, msg.source)
    app.server.broadcast(
        EventMessage(event="estop", t=_now(app), message=f"{msg.source} from {client.peer}")
    )


async def _reset(app: GatewayApp, client: ClientInfo, msg: ResetCommand) -> None:
    app.engine.submit(Reset())  # the supervisor decides (refused while moving)


async def _start_protocol(app: GatewayApp, client: ClientInfo, msg: StartProtocolCommand) -> None:
    if app.rom.running:
        raise ProtocolError(
            "a range-of-motion check is running: capture or cancel it first", None, "start_protocol"
        )
    await app.sessions.start(msg)


async def _rom_check_start(app: GatewayApp, client: ClientInfo, msg: RomCheckStartCommand) -> None:
    roles = (app.mode, app.direction, app.pattern)
    app.rom.start(msg.side, msg.method, protocol_busy=app.sessions.busy, limb_roles=roles)


async def _rom_check_capture(
    app: GatewayApp, client: ClientInfo, msg: RomCheckCaptureCommand
) -> None:
    app.rom.capture()  # the rom_check message carries the result to every console


async def _rom_check_cancel(
    app: GatewayApp, client: ClientInfo, msg: RomCheckCancelCommand
) -> None:
    app.rom.cancel()


async def _pause(app: GatewayApp, client: ClientInfo, msg: PauseCommand) -> None:
    _require_running(app, "pause")
    app.runner.pause()


async def _resume(app: GatewayApp, client: ClientInfo, msg: ResumeCommand) -> None:
    _require_running(app, "resume")
    if app.engine.fault is not None:
        raise ProtocolError("a fault is latched: reset it first", None, "resume")
    app.runner.resume()


async def _stop(app: GatewayApp, client: ClientInfo, msg: StopCommand) -> None:
    _require_running(app, "stop")
    app.runner.stop()


async def _set_mode(app: GatewayApp, client: ClientInfo, msg: SetModeCommand) -> None:
    if app.rom.running:
        raise ProtocolError(
            "a range-of-motion check is running: capture or cancel it first", None, "set_mode"
        )
    if app.limb is not None and app.interactive:
        app.limb.set_mode(msg.mode, msg.direction, msg.pattern)
    app.mode, app.direction, app.pattern = msg.mode, msg.direction, msg.pattern
    app.server.broadcast(
        EventMessage(
            event="mode_changed", t=_now(app), message=f"{msg.mode} {msg.direction} {msg.pattern}"
        )
    )
    app.server.push_state()


async def _set_driver(app: GatewayApp, client: ClientInfo, msg: SetDriverCommand) -> None:
    if not app.interactive or app.limb is None:
        raise ProtocolError("only the simulator has a virtual subject", "driver", "set_driver")
    if app.limb.use_browser(msg.driver == "browser"):
        app.server.broadcast(
            EventMessage(event="mode_changed", t=_now(app), message=f"driver: {msg.driver}")
        )
        # Every tab's toggle follows the state: send it now, not at the next poll.
        app.server.push_state()


async def _limb_input(app: GatewayApp, client: ClientInfo, msg: LimbInputCommand) -> None:
    if not app.interactive or app.limb is None:
        raise ProtocolError(
            "limb input needs the interactive simulator (python -m gateway --interactive)",
            None,
            "limb_input",
        )
    active = app.active_side()
    if msg.side is not None and msg.side != active:
        raise ProtocolError(
            f"only the active limb (side {active}, per the direction) can be driven",
            "side",
            "limb_input",
        )
    if msg.position_deg is not None:
        app.limb.set_input(position_rad=math.radians(msg.position_deg))
    else:
        assert msg.velocity_dps is not None
        app.limb.set_input(velocity_rad_s=math.radians(msg.velocity_dps))


async def _ping(app: GatewayApp, client: ClientInfo, msg: PingCommand) -> PongMessage:
    return PongMessage(id=msg.id, t=msg.t, server_t=_now(app))


def _table(*rows: Command) -> Mapping[str, Command]:
    table = {row.type: row for row in rows}
    # Every row has its permission; every command but renew (the server's) has a row.
    missing = set(PERMISSIONS) - set(table) - {"renew"}
    unknown = set(table) - set(PERMISSIONS)
    if missing or unknown:  # pragma: no cover - a programming error, caught at import
        raise RuntimeError(f"command table: no row for {missing}, no permission for {unknown}")
    return MappingProxyType(table)


#: Command type → its row (message class, handler, permission).
COMMANDS: Mapping[str, Command] = _table(
    Command(EstopCommand, _estop),
    Command(StopCommand, _stop),
    Command(PingCommand, _ping),
    Command(LimbInputCommand, _limb_input),
    Command(SetDriverCommand, _set_driver),
    Command(StartProtocolCommand, _start_protocol),
    Command(PauseCommand, _pause),
    Command(ResumeCommand, _resume),
    Command(ResetCommand, _reset),
    Command(SetModeCommand, _set_mode),
    Command(RomCheckStartCommand, _rom_check_start),
    Command(RomCheckCaptureCommand, _rom_check_capture),
    Command(RomCheckCancelCommand, _rom_check_cancel),
)
