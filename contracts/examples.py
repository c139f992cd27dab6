"""Example websocket messages, built from the models (so they are valid by
construction): the front end's tests are built from these instead of literals
typed by hand (``python -m contracts fixtures`` writes
frontend/src/live/generated/fixtures.ts)."""

from __future__ import annotations

from pydantic import BaseModel

from contracts.ws import (
    DifficultyMessage,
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
    RomCheckCancelCommand,
    RomCheckCaptureCommand,
    RomCheckMessage,
    RomCheckStartCommand,
    SamplesMessage,
    SetDriverCommand,
    SetModeCommand,
    StartProtocolCommand,
    StateMessage,
    StopCommand,
)
from training.difficulty import Difficulty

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
    narrower = Difficulty(band_width_deg=3.6, speed_dps=8.9, peak_scale=1.11)
    harder_reason = (
        "band narrowed from 4.0° to 3.6°, speed raised from 8.0°/s to 8.9°/s and peaks raised "
        "from ×1.00 to ×1.11 because band error was below target (Δk = −0.105)"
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
        # An adaptive phase (SPEC §8): task 0 went well, task 1 will be a little harder.
        "difficulty_harder": DifficultyMessage(
            t=31.0,
            phase_index=0,
            task_index=1,
            difficulty=narrower,
            previous=Difficulty(),
            direction="harder",
            reason=harder_reason,
            patient_message="The next task will be a little harder.",
            delta_k=-0.105,
        ),
        "difficulty_easier": DifficultyMessage(
            t=61.0,
            phase_index=0,
            task_index=2,
            difficulty=Difficulty(),
            previous=narrower,
            direction="easier",
            reason="band widened from 3.6° to 4.0°, speed lowered from 8.9°/s to 8.0°/s and "
            "peaks lowered from ×1.11 to ×1.00 because score was below target (Δk = +0.105)",
            patient_message="The next task will be a little easier.",
            delta_k=0.105,
        ),
        # A newly opened tab learns the current difficulty from the state.
        "state_adaptive": StateMessage(
            t=32.0,
            rig_state="active",
            master=1,
            mode="active-assisted",
            direction="left-to-right",
            pattern="bimanual",
            driver="virtual",
            protocol=running.model_copy(
                update={
                    "protocol": "adaptive-demo",
                    "task_index": 1,
                    "task_count": 4,
                    "step": "rest",
                    "difficulty": narrower,
                    "difficulty_reason": harder_reason,
                }
            ),
        ),
        "rom_check": RomCheckMessage(
            status="running",
            side="left",
            method="passive",
            t=3.0,
            angle_deg=42.5,
            min_deg=-2.0,
            max_deg=95.0,
            limit_min_deg=-30.0,
            limit_max_deg=150.0,
        ),
        "rom_check_captured": RomCheckMessage(
            status="captured",
            side="left",
            method="passive",
            t=9.0,
            angle_deg=40.0,
            min_deg=-2.0,
            max_deg=110.0,
            limit_min_deg=-30.0,
            limit_max_deg=150.0,
            message="captured",
        ),
        "rom_check_faulted": RomCheckMessage(
            status="faulted",
            side="right",
            method="active",
            t=9.0,
            angle_deg=150.5,
            min_deg=0.0,
            max_deg=149.8,
            limit_min_deg=-30.0,
            limit_max_deg=150.0,
            fault_code="position",
            message="the rig latched a position fault during the check: terminal 2 outside "
            "position limits. Both handles are free; nothing was captured. Reset the fault, "
            "then start the check again",
        ),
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
        "rom_check_start": RomCheckStartCommand(
            type="rom_check_start", side="right", method="active"
        ),
        "rom_check_capture": RomCheckCaptureCommand(type="rom_check_capture"),
        "rom_check_cancel": RomCheckCancelCommand(type="rom_check_cancel"),
    }
