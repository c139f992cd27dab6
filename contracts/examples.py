"""Example websocket messages, built from the models (so they are valid by
construction): the front end's tests are built from these instead of literals
typed by hand (``python -m contracts fixtures`` writes
frontend/src/live/generated/fixtures.ts)."""

from __future__ import annotations

from pydantic import BaseModel

from contracts.ws import (
    ErrorMessage,
    EstopCommand,
    EventMessage,
    FaultMessage,
    HelloMessage,
    LimbInputCommand,
    PauseCommand,
    PingCommand,
    PongMessage,
    ProtocolStatus,
    ReferenceMessage,
    RenewCommand,
    ResetCommand,
    ResumeCommand,
    SamplesMessage,
    SetDriverCommand,
    SetModeCommand,
    StartProtocolCommand,
    StateMessage,
    StopCommand,
)

__all__ = ["client_examples", "server_examples"]


def server_examples() -> dict[str, BaseModel]:
    """One or more examples of every gateway → browser message, by name."""
    running = ProtocolStatus(
        status="running",
        protocol="quick-demo",
        phase_index=0,
        phase_count=1,
        task_index=0,
        task_count=2,
        attempt=1,
        step="countdown",
        countdown_s=2.5,
    )
    return {
        "hello": HelloMessage(rig="sim", gateway_version="0.1.0", auth="none"),
        "hello_serial": HelloMessage(rig="serial", gateway_version="0.1.0", auth="token"),
        # A rig that is up, nothing running: every field at its default.
        "state_idle": StateMessage(t=1.0, rig_state="active"),
        "state_running": StateMessage(
            t=10.0,
            rig_state="active",
            master=1,
            mode="active-assisted",
            direction="left-to-right",
            pattern="bimanual",
            driver="virtual",
            protocol=running,
        ),
        "samples": SamplesMessage(
            seq=1,
            t=[1.0, 1.001],
            theta_1=[30.0, 30.1],
            theta_2=[29.5, 29.6],
            theta_ref=[None, None],
            theta_upper=[None, None],
            theta_lower=[None, None],
            omega_1=[10.0, 10.0],
            omega_2=[9.8, 9.9],
            duty=[0.05, 0.05],
        ),
        "event_score": EventMessage(
            event="score", t=30.0, phase_index=0, task_index=0, attempt=1, score=72.5, passed=True
        ),
        "event_task_start": EventMessage(
            event="task_start", t=70.0, phase_index=0, task_index=1, attempt=2
        ),
        "fault": FaultMessage(reason="e-stop pressed", code="estop", t=12.0),
        "error": ErrorMessage(
            message="limb input needs the interactive simulator", command="limb_input"
        ),
        "reference": ReferenceMessage(
            t0=5.0, dt=0.02, theta_upper=[2.0, 3.0], theta_lower=[-2.0, -1.0]
        ),
        "pong": PongMessage(id=1, t=0.5, server_t=10.0),
    }


def client_examples() -> dict[str, BaseModel]:
    """An example of every browser → gateway command, by name."""
    return {
        "estop": EstopCommand(type="estop", source="button"),
        "reset": ResetCommand(type="reset", confirm=True),
        "start_protocol": StartProtocolCommand(type="start_protocol", protocol="quick-demo"),
        "pause": PauseCommand(type="pause"),
        "resume": ResumeCommand(type="resume"),
        "stop": StopCommand(type="stop"),
        "set_mode": SetModeCommand(
            type="set_mode", mode="active-assisted", direction="left-to-right", pattern="bimanual"
        ),
        "limb_input": LimbInputCommand(type="limb_input", velocity_dps=20.0),
        "limb_input_position": LimbInputCommand(type="limb_input", position_deg=40.0),
        "set_driver": SetDriverCommand(type="set_driver", driver="browser"),
        "ping": PingCommand(type="ping", id=1, t=0.5),
        "renew": RenewCommand(type="renew", ticket="fresh-1"),
    }
