"""The gateway's part of "the envelope only narrows" (issue 12 item 1).

Every path that sets limits — an assigned session (subject ROM + session
position_limits), an inline protocol or template over the websocket, any
websocket command, the serial firmware LIMITS frame — is tried with random
inputs: none produces an envelope wider than the rig's. The reproduction from
the issue (ROM −180…180°, a protocol peak of 170°) is refused before it starts,
and limits that get through are clamped to the rig's 150°.
"""

from __future__ import annotations

import asyncio
import math
import threading
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import httpx
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from contracts.ws import ProtocolError
from gateway.app import GatewayApp
from gateway.control.safety import FaultCode, SafetyLimits
from gateway.engine import SetLimits
from gateway.loop.scheduler import LoopMode
from gateway.rig.base import COUNTS_PER_MOTOR_REV
from gateway.rig.serial.driver import SerialRigConfig, firmware_limits
from gateway.rig.sim.params import RigParams
from gateway.rig.sim.rig import SimRig
from gateway.rig.sim.subject import SubjectConfig, VirtualSubject, gravity_from_params
from gateway.session.backend_client import BackendClient
from gateway.session.sync import Assignment
from tests.gateway.stream.test_ws_server import (
    make_options,
    make_settings,
    open_reader,
    started,
    until,
)
from tests.gateway.test_app import FakeBackend
from training.envelope import Envelope, EnvelopeError, protocol_violations
from training.protocol import TEMPLATES, get_template
from training.schemas import ProtocolSpec, min_duration_s

RIG = Envelope.symmetric_deg(-30.0, 150.0)
TOL = 1e-12


def _protocol(peaks_deg: list[float], base_deg: float = 0.0) -> ProtocolSpec:
    """quick-demo with one task whose peaks are given (fast, long enough to fit them)."""
    spec = get_template("quick-demo")
    phase = spec.phases[0]
    nominal = phase.tasks[0]
    need = min_duration_s(60.0, peaks_deg, base_deg, nominal.lead_in_s, nominal.min_dwell_s)
    task = nominal.model_copy(
        update={
            "peaks_deg": peaks_deg,
            "base_angle_deg": base_deg,
            "speed_dps": 60.0,
            "duration_s": max(nominal.duration_s, math.ceil(need) + 1.0),
        }
    )
    return ProtocolSpec.model_validate(
        spec.model_copy(
            update={"phases": [phase.model_copy(update={"tasks": [task], "rest_s": 1.0})]}
        ).model_dump(mode="json")
    )


def _deg_limits(lo1: float, hi1: float, lo2: float, hi2: float) -> dict[str, float]:
    return {
        "theta_1_min_deg": lo1,
        "theta_1_max_deg": hi1,
        "theta_2_min_deg": lo2,
        "theta_2_max_deg": hi2,
    }


angle = st.floats(-400.0, 400.0, allow_nan=False)
ranges = st.tuples(angle, angle).map(sorted)
limits_deg = st.tuples(ranges, ranges).map(
    lambda r: _deg_limits(r[0][0], r[0][1], r[1][0], r[1][1])
)
# Also malformed layers: a missing bound, a string, NaN — each must be refused.
odd_limits = st.one_of(
    limits_deg,
    limits_deg.map(lambda d: {k: v for k, v in d.items() if k != "theta_2_max_deg"}),
    limits_deg.map(lambda d: {**d, "theta_1_min_deg": "-180"}),
    limits_deg.map(lambda d: {**d, "theta_1_max_deg": math.nan}),
)
peaks = st.lists(st.floats(-200.0, 200.0).filter(lambda a: abs(a) >= 1.0), min_size=1, max_size=3)


def _within_rig(limits: SafetyLimits) -> bool:
    return limits.envelope.within(RIG, TOL)


@pytest.fixture(scope="module")
def idle_gateway(tmp_path_factory: pytest.TempPathFactory) -> Iterator[GatewayApp]:
    """Built, not started: its limit paths are plain methods."""
    gw = GatewayApp(
        make_settings(tmp_path_factory.mktemp("env")),
        make_options(loop_mode=LoopMode.FAST, stream_process=False),
    )
    yield gw


# -------------------------------------------------------- assigned sessions
@given(session=odd_limits, protocol_peaks=peaks)
@settings(
    max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
def test_an_assignment_never_widens_the_rig(
    idle_gateway: GatewayApp,
    session: dict[str, Any],
    protocol_peaks: list[float],
) -> None:
    """The backend sends one envelope (session ∩ the subject's range of motion, issue 14
    item 2); whatever it holds, the gateway never runs wider than the rig or than it."""
    gw = idle_gateway
    assignment = Assignment("s", {}, session)
    try:
        limits = gw.sessions.session_limits(assignment)
    except (EnvelopeError, ValueError):
        return  # malformed or disjoint: refused with a message (start_protocol → error)
    assert _within_rig(limits)
    # ... and within every layer it was given.
    assert limits.envelope.within(Envelope.from_deg(session), TOL)
    # The other limits are the gateway's own.
    assert limits.current_max_a == gw.default_limits.current_max_a
    # A protocol is refused before it starts iff an angle leaves the envelope.
    spec = _protocol(protocol_peaks)
    bad = protocol_violations(spec, limits.envelope)
    if bad:
        with pytest.raises(ProtocolError) as caught:
            gw.sessions.check_fits(spec, limits, "session_id", "start_protocol")
        assert caught.value.field == "session_id" and "°" in caught.value.message
    else:
        gw.sessions.check_fits(spec, limits, "session_id", "start_protocol")


@given(lo=angle, width=st.floats(0.01, 800.0))
@settings(
    max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
def test_whatever_reaches_apply_limits_is_clamped_to_the_rig(
    idle_gateway: GatewayApp,
    lo: float,
    width: float,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    sent: list[Any] = []
    monkeypatch.setattr(idle_gateway.engine, "submit", sent.append)
    try:
        wide = SafetyLimits.from_rom_deg(lo, lo + width)
    except ValueError:
        return
    try:
        idle_gateway.sessions.apply_limits(wide)
    except EnvelopeError:
        assert not sent  # no overlap with the rig: nothing is sent
        return
    (cmd,) = sent
    assert isinstance(cmd, SetLimits) and _within_rig(cmd.limits)


def test_the_gateways_own_options_cannot_widen_its_settings(tmp_path: Path) -> None:
    wide = SafetyLimits.from_rom_deg(-180.0, 180.0, current_max_a=2.0)
    gw = GatewayApp(make_settings(tmp_path), make_options(limits=wide, stream_process=False))
    assert gw.default_limits.envelope == RIG and gw.default_limits.current_max_a == 2.0
    assert gw.engine.supervisor.limits.envelope == RIG
    narrow = GatewayApp(
        make_settings(tmp_path, rig_position_min_deg=-10.0, rig_position_max_deg=120.0),
        make_options(limits=wide, stream_process=False),
    )
    assert narrow.hard_envelope == Envelope.symmetric_deg(-10.0, 120.0)


def test_limits_the_firmware_reports_narrow_the_rig(tmp_path: Path) -> None:
    class ReportingRig(SimRig):  # a rig that reports its own hard limits
        hard_limits = Envelope.symmetric_deg(-5.0, 120.0)

    params = RigParams(seed=0)
    rig = ReportingRig(
        params, VirtualSubject(SubjectConfig(seed=0), gravity_torque=gravity_from_params(params))
    )
    gw = GatewayApp(
        make_settings(tmp_path),
        make_options(loop_mode=LoopMode.FAST, stream_process=False),
        rig=rig,
    )
    assert gw.hard_envelope == Envelope.symmetric_deg(-5.0, 120.0)
    limits = gw.sessions.session_limits(Assignment("s", {}, _deg_limits(-180, 180, -180, 180)))
    assert limits.envelope == Envelope.symmetric_deg(-5.0, 120.0)
    # ... and the backend hears them with every heartbeat, to schedule inside them.
    assert gw._heartbeat_state()["detail"]["position_limits_deg"] == _deg_limits(
        -5.0, 120.0, -5.0, 120.0
    )


# ------------------------------------------------------ serial LIMITS frame
@given(host=limits_deg, hard=st.none() | limits_deg, margin=st.floats(0.0, math.radians(10.0)))
@settings(max_examples=300, deadline=None)
def test_the_firmware_backstop_never_exceeds_the_firmwares_hard_limits(
    host: dict[str, float], hard: dict[str, float] | None, margin: float
) -> None:
    try:
        hard_env = Envelope.from_deg(hard) if hard is not None else None
        host_env = Envelope.from_deg(host)
        limits = SafetyLimits().with_envelope(host_env)
    except (EnvelopeError, ValueError):
        return
    cfg = SerialRigConfig(position_margin_rad=margin)
    gear = (66.0, 66.0)
    try:
        frame = firmware_limits(limits, gear, cfg, hard_limits=hard_env)
    except EnvelopeError:
        assert hard_env is not None  # the host's limits lie entirely outside the hardware's
        return
    k = COUNTS_PER_MOTOR_REV * 66.0 / (2 * math.pi)
    for side, (lo, hi) in (
        (1, (frame.pos_min_1, frame.pos_max_1)),
        (2, (frame.pos_min_2, frame.pos_max_2)),
    ):
        h_lo, h_hi = host_env.bounds_rad(side)
        # the backstop lies outside the host's envelope by at most the margin ...
        assert lo >= math.floor((h_lo - margin) * k) and hi <= math.ceil((h_hi + margin) * k)
        if hard_env is not None:
            f_lo, f_hi = hard_env.bounds_rad(side)
            # ... and never past the firmware's own limits (one count of rounding)
            assert lo >= math.floor(f_lo * k) and hi <= math.ceil(f_hi * k)


# -------------------------------------------------------- websocket commands
class _LoopThread:
    """One started gateway on its own event loop, so hypothesis examples can share it."""

    def __init__(self, tmp: Path) -> None:
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self.thread.start()
        self.gw: GatewayApp = self.run(
            started(
                GatewayApp(
                    make_settings(tmp),
                    make_options(loop_mode=LoopMode.FAST, stream_process=False, countdown_s=0.05),
                )
            )
        )
        self.sent: list[SafetyLimits] = []
        submit = self.gw.engine.submit

        def spy(cmd: Any) -> None:
            if isinstance(cmd, SetLimits):
                self.sent.append(cmd.limits)
            submit(cmd)

        self.gw.engine.submit = spy  # type: ignore[method-assign]

    def run(self, coro: Any) -> Any:
        return asyncio.run_coroutine_threadsafe(coro, self.loop).result(timeout=120)

    def close(self) -> None:
        self.run(self.gw.stop())
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(timeout=10)


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[_LoopThread]:
    lt = _LoopThread(tmp_path_factory.mktemp("live"))
    try:
        yield lt
    finally:
        lt.close()


commands = st.one_of(
    st.builds(
        lambda p: {"type": "start_protocol", "spec": _protocol(p).model_dump(mode="json")}, peaks
    ),
    st.sampled_from(sorted(TEMPLATES)).map(lambda n: {"type": "start_protocol", "protocol": n}),
    st.just({"type": "start_protocol", "session_id": "sess-x"}),
    st.builds(
        lambda m, d, p: {"type": "set_mode", "mode": m, "direction": d, "pattern": p},
        st.sampled_from(["passive-driven", "active-assisted", "active-resisted"]),
        st.sampled_from(["left-to-right", "right-to-left"]),
        st.sampled_from(["bimanual", "unilateral"]),
    ),
    st.builds(lambda a: {"type": "limb_input", "position_deg": a}, st.floats(-170, 170)),
    st.sampled_from(
        [
            {"type": "pause"},
            {"type": "resume"},
            {"type": "stop"},
            {"type": "reset"},
            {"type": "set_driver", "driver": "virtual"},
        ]
    ),
)


@given(script=st.lists(commands, min_size=1, max_size=6), session=limits_deg)
@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
def test_no_websocket_command_sequence_widens_the_envelope(
    live: _LoopThread,
    script: list[dict[str, Any]],
    session: dict[str, float],
) -> None:
    gw = live.gw
    # The backend's (or an attacker's) assignment: any session limits.
    gw.sync = SimpleNamespace(
        assignment=Assignment(  # type: ignore[assignment]
            "sess-x", _protocol([60.0]).model_dump(mode="json"), session
        )
    )

    async def play() -> None:
        r = await open_reader(gw)
        try:
            for cmd in script:
                await r.send(cmd)
                await asyncio.sleep(0.02)
                assert _within_rig(gw.engine.supervisor.limits)
            await r.send({"type": "stop"})
            await until(lambda: gw.sessions.run_task is None or gw.sessions.run_task.done())
            await r.send({"type": "set_driver", "driver": "virtual"})
        finally:
            await r.close()

    live.run(play())
    # Every SetLimits the gateway ever submitted (sessions that started and ended).
    assert all(_within_rig(lim) for lim in live.sent)
    assert _within_rig(gw.engine.supervisor.limits)


# ------------------------------------------------- the reproduction
async def test_rom_minus_180_to_180_and_a_170_degree_peak_cannot_pass_150(
    tmp_path: Path,
) -> None:
    """Subject ROM −180…180° and a protocol peak of 170°: refused before it starts;
    limits that get through are clamped to the rig's 150°, and a handle pushed
    past it trips the position limit."""
    wide = _deg_limits(-180, 180, -180, 180)
    fake = FakeBackend(
        {
            "session_id": "sess-1",
            "protocol": _protocol([170.0]).model_dump(mode="json"),
            "position_limits": wide,
        }
    )
    client = BackendClient(
        "http://backend.test", "rig_token", transport=httpx.MockTransport(fake.handler)
    )
    settings_ = make_settings(tmp_path, backend_url="http://backend.test", rig_token="rig_token")
    gw = await started(
        GatewayApp(
            settings_,
            make_options(
                loop_mode=LoopMode.SELF_CLOCKED,
                realtime=True,
                heartbeat_interval_s=0.1,
                countdown_s=0.2,
            ),
            backend=client,
        )
    )
    try:
        await until(lambda: gw.sync is not None and gw.sync.assignment is not None)
        r = await open_reader(gw)
        # 1. The assigned session is refused before it starts, naming field and degrees.
        mark = await r.send({"type": "start_protocol", "session_id": "sess-1"})
        err = await r.wait_for(lambda m: m["type"] == "error", after=mark)
        assert err["field"] == "session_id"
        assert "peaks_deg[0]=170°" in err["message"] and "[-30, 150]°" in err["message"]
        # 2. The same protocol inline, and a template cannot get round it.
        mark = await r.send(
            {"type": "start_protocol", "spec": _protocol([170.0]).model_dump(mode="json")}
        )
        err = await r.wait_for(lambda m: m["type"] == "error", after=mark)
        assert err["field"] == "spec" and "170°" in err["message"]
        assert not gw.runner.running and fake.statuses == []
        assert not any(m["type"] == "event" and m["event"] == "protocol_start" for m in r.messages)
        # 3. A protocol that fits runs, with the assignment's −180…180° clamped to 150°.
        fake.assignment = {
            **fake.assignment,
            "protocol": _protocol([100.0]).model_dump(mode="json"),
        }
        await until(
            lambda: (
                gw.sync is not None
                and gw.sync.assignment is not None
                and gw.sync.assignment.protocol["phases"][0]["tasks"][0]["peaks_deg"] == [100.0]
            )
        )
        await r.send({"type": "start_protocol", "session_id": "sess-1"})
        await r.wait_for(lambda m: m["type"] == "event" and m["event"] == "task_start")
        lim = gw.engine.supervisor.limits
        assert math.isclose(lim.theta_1_max_rad, math.radians(150.0))
        assert math.isclose(lim.theta_2_min_rad, math.radians(-30.0))
        # 4. A handle pushed on past 150° (a bench torque, as a strong arm would) now
        #    trips the position limit at the rig's 150°, not at the record's 180°.
        #    Paused, so the handles are free and only the position limit can trip.
        assert isinstance(gw.rig, SimRig)
        mark = await r.send({"type": "pause"})
        await r.wait_for(
            lambda m: m["type"] == "state" and m["protocol"]["status"] == "paused", after=mark
        )
        mark = len(r.messages)
        rig = gw.rig

        async def push() -> None:  # a ramp, not a jolt: no acceleration trip first
            while True:
                rig.external_torque_1_nm = min(rig.external_torque_1_nm + 0.02, 3.0)
                await asyncio.sleep(0.02)

        pusher = asyncio.create_task(push())
        try:
            fault = await r.wait_for(lambda m: m["type"] == "fault", after=mark)
        finally:
            pusher.cancel()
            rig.external_torque_1_nm = 0.0
        assert fault["code"] == "position", fault
        assert "150.0]°" in fault["detail"], fault
        assert gw.engine.fault is not None and gw.engine.fault.code is FaultCode.POSITION
        reached = max(max(m["theta_1"]) for m in r.messages[mark:] if m["type"] == "samples")
        assert reached < 150.0, reached  # tripped on the predicted stop, before the limit
        await r.close()
    finally:
        await gw.stop()
