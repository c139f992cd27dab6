"""Websocket message schema (docs/websocket-protocol.md)."""

from __future__ import annotations

import contextlib
import json
import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from contracts.ws import (
    MAX_CLIENT_MESSAGE_BYTES,
    NULLABLE_CHANNELS,
    SAMPLE_CHANNELS,
    SCHEMA_VERSION,
    ErrorMessage,
    EstopCommand,
    EventMessage,
    FaultInfo,
    FaultMessage,
    HelloMessage,
    LimbInputCommand,
    LoopHealth,
    PauseCommand,
    PingCommand,
    PongMessage,
    ProtocolError,
    ProtocolStatus,
    RenewCommand,
    ResetCommand,
    ResumeCommand,
    RomCheckCancelCommand,
    RomCheckCaptureCommand,
    RomCheckStartCommand,
    SamplesMessage,
    SetDriverCommand,
    SetModeCommand,
    StartProtocolCommand,
    StateMessage,
    StopCommand,
    encode_message,
    json_schemas,
    parse_client_message,
    parse_server_message,
)
from gateway.stream.messages import encode_samples

# ------------------------------------------------------------ valid commands

VALID: list[tuple[dict[str, Any], type]] = [
    ({"type": "estop"}, EstopCommand),
    ({"type": "estop", "source": "keyboard"}, EstopCommand),
    ({"type": "reset", "confirm": True}, ResetCommand),
    ({"type": "start_protocol", "protocol": "training-1"}, StartProtocolCommand),
    (
        {
            "type": "start_protocol",
            "spec": {"phases": [{"mode": "active-assisted", "tasks": 7, "rest_s": 30.0}]},
            "subject_id": "2f6c1a2e-4c7b-4a0e-9f51-1d2b3c4d5e6f",
            "session_id": "s-12",
        },
        StartProtocolCommand,
    ),
    ({"type": "pause"}, PauseCommand),
    ({"type": "resume"}, ResumeCommand),
    ({"type": "stop"}, StopCommand),
    (
        {
            "type": "set_mode",
            "mode": "passive-driven",
            "direction": "right-to-left",
            "pattern": "unilateral",
        },
        SetModeCommand,
    ),
    ({"type": "limb_input", "position_deg": 42.5}, LimbInputCommand),
    ({"type": "limb_input", "velocity_dps": -8, "side": 2}, LimbInputCommand),
    ({"type": "set_driver", "driver": "browser"}, SetDriverCommand),
    ({"type": "set_driver", "driver": "virtual"}, SetDriverCommand),
    (
        {"type": "start_protocol", "session_id": "5d33fb8b-0a53-42f3-b5ac-a93b67aec434"},
        StartProtocolCommand,
    ),
    ({"type": "ping"}, PingCommand),
    ({"type": "ping", "id": 7, "t": 1234.5}, PingCommand),
    ({"type": "ping", "id": "abc"}, PingCommand),
    ({"type": "renew", "ticket": "eyJhbGciOiJFZERTQSJ9.e30.c2ln"}, RenewCommand),
    ({"type": "rom_check_start", "side": "left", "method": "passive"}, RomCheckStartCommand),
    ({"type": "rom_check_start", "side": "right", "method": "active"}, RomCheckStartCommand),
    ({"type": "rom_check_capture"}, RomCheckCaptureCommand),
    ({"type": "rom_check_cancel"}, RomCheckCancelCommand),
]


@pytest.mark.parametrize(("msg", "cls"), VALID)
def test_every_command_parses(msg: dict[str, Any], cls: type) -> None:
    text = json.dumps(msg)
    for raw in (text, text.encode()):
        parsed = parse_client_message(raw)
        assert type(parsed) is cls
        dumped = parsed.model_dump()
        assert {k: dumped[k] for k in msg} == msg


def test_every_command_type_is_covered() -> None:
    client = json_schemas()["client"]
    tags = set(client["discriminator"]["mapping"])
    assert tags == {m["type"] for m, _ in VALID}


@pytest.mark.parametrize(
    ("mode", "direction", "pattern"),
    [
        (m, d, p)
        for m in ("passive-driven", "active-assisted", "active-resisted")
        for d in ("left-to-right", "right-to-left")
        for p in ("bimanual", "unilateral")
    ],
)
def test_all_mode_literals(mode: str, direction: str, pattern: str) -> None:
    msg = parse_client_message(
        json.dumps({"type": "set_mode", "mode": mode, "direction": direction, "pattern": pattern})
    )
    assert isinstance(msg, SetModeCommand)
    assert (msg.mode, msg.direction, msg.pattern) == (mode, direction, pattern)


# ------------------------------------------------------------ bad input

BAD: list[tuple[str | bytes, str | None]] = [
    # malformed JSON / not an object → the message as a whole
    ("{", None),
    ('{"type": "estop",}', None),
    ("", None),
    ("[1, 2]", None),
    ('"estop"', None),
    ("null", None),
    (b"\xff\xfe{}", None),
    ("[" * 5000 + "]" * 5000, None),
    # type
    ("{}", "type"),
    ('{"type": "launch_missiles"}', "type"),
    ('{"type": 3}', "type"),
    ('{"type": null}', "type"),
    # unknown and mistyped fields
    ('{"type": "pause", "now": true}', "now"),
    ('{"type": "estop", "source": "telepathy"}', "source"),
    ('{"type": "reset"}', "confirm"),
    ('{"type": "reset", "confirm": false}', "confirm"),
    ('{"type": "reset", "confirm": "yes"}', "confirm"),
    ('{"type": "reset", "confirm": 1}', "confirm"),
    ('{"type": "start_protocol"}', "protocol"),
    ('{"type": "start_protocol", "protocol": "a", "spec": {}}', "protocol"),
    ('{"type": "start_protocol", "protocol": ""}', "protocol"),
    ('{"type": "start_protocol", "protocol": 5}', "protocol"),
    ('{"type": "start_protocol", "spec": [1, 2]}', "spec"),
    ('{"type": "start_protocol", "protocol": "a", "subject_id": 12}', "subject_id"),
    ('{"type": "start_protocol", "protocol": "a", "session_id": "' + "x" * 65 + '"}', "session_id"),
    (
        '{"type": "set_mode", "mode": "active-assisted", "direction": "up", "pattern": "bimanual"}',
        "direction",
    ),
    (
        '{"type": "set_mode", "mode": "active", '
        '"direction": "left-to-right", "pattern": "bimanual"}',
        "mode",
    ),
    ('{"type": "set_mode", "mode": "active-assisted", "direction": "left-to-right"}', "pattern"),
    ('{"type": "limb_input"}', "position_deg"),
    ('{"type": "limb_input", "position_deg": 1, "velocity_dps": 1}', "position_deg"),
    ('{"type": "limb_input", "position_deg": "10"}', "position_deg"),
    ('{"type": "limb_input", "position_deg": NaN}', "position_deg"),
    ('{"type": "limb_input", "position_deg": Infinity}', "position_deg"),
    ('{"type": "limb_input", "position_deg": 1e400}', "position_deg"),
    ('{"type": "limb_input", "position_deg": 361}', "position_deg"),
    ('{"type": "limb_input", "velocity_dps": -1e6}', "velocity_dps"),
    ('{"type": "limb_input", "velocity_dps": 1, "side": 3}', "side"),
    ('{"type": "limb_input", "velocity_dps": 1, "side": true}', "side"),
    ('{"type": "ping", "id": [1]}', "id"),
    ('{"type": "ping", "t": "now"}', "t"),
    ('{"type": "rom_check_start", "side": "middle", "method": "passive"}', "side"),
    ('{"type": "rom_check_start", "side": 1, "method": "passive"}', "side"),
    ('{"type": "rom_check_start", "side": "left", "method": "goniometer"}', "method"),
    ('{"type": "rom_check_start", "side": "left"}', "method"),
    ('{"type": "rom_check_capture", "min_deg": 3}', "min_deg"),
]


@pytest.mark.parametrize(("raw", "field"), BAD)
def test_bad_input_names_the_field(raw: str | bytes, field: str | None) -> None:
    with pytest.raises(ProtocolError) as info:
        parse_client_message(raw)
    err = info.value
    assert err.field == field, err
    assert err.message
    out = err.to_message()
    assert isinstance(out, ErrorMessage)
    back = json.loads(encode_message(out))
    assert back["type"] == "error" and back["field"] == field and back["message"]


def test_error_names_the_command() -> None:
    with pytest.raises(ProtocolError) as info:
        parse_client_message('{"type": "limb_input", "position_deg": "x"}')
    assert info.value.command == "limb_input"
    assert "position_deg" in str(info.value)


def test_oversize_rejected() -> None:
    pad = "x" * MAX_CLIENT_MESSAGE_BYTES
    big = json.dumps({"type": "start_protocol", "spec": {"notes": pad}})
    for raw in (big, big.encode()):
        with pytest.raises(ProtocolError) as info:
            parse_client_message(raw)
        assert info.value.field is None and "larger" in info.value.message
    # Multi-byte characters count as bytes, not characters.
    wide = '{"type": "start_protocol", "spec": {"n": "' + "é" * 33_000 + '"}}'
    assert len(wide) < MAX_CLIENT_MESSAGE_BYTES < len(wide.encode())
    with pytest.raises(ProtocolError):
        parse_client_message(wide)
    # Just under the limit is fine.
    ok = json.dumps({"type": "start_protocol", "spec": {"n": "x" * 60_000}})
    assert isinstance(parse_client_message(ok), StartProtocolCommand)


@given(st.one_of(st.text(max_size=300), st.binary(max_size=300)))
def test_arbitrary_input_only_raises_protocol_error(raw: str | bytes) -> None:
    with contextlib.suppress(ProtocolError):
        parse_client_message(raw)


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=10),
    lambda kids: (
        st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=8), kids, max_size=4)
    ),
    max_leaves=20,
)


@given(st.dictionaries(st.text(max_size=12), json_values, max_size=6))
def test_arbitrary_objects_only_raise_protocol_error(obj: dict[str, Any]) -> None:
    obj.setdefault("type", "limb_input")
    try:
        parse_client_message(json.dumps(obj))
    except ProtocolError as e:
        assert e.field is None or isinstance(e.field, str)


# ------------------------------------------------------------ samples

finite = st.floats(-1e6, 1e6, allow_nan=False)
maybe = st.one_of(finite, st.just(math.nan), st.just(math.inf), st.none())


@given(
    st.integers(1, 60).flatmap(
        lambda n: st.tuples(
            st.lists(st.floats(0, 1e5), min_size=n, max_size=n),
            st.lists(st.lists(maybe, min_size=n, max_size=n), min_size=8, max_size=8),
        )
    ),
    st.integers(0, 2**31),
    st.integers(0, 10**6),
)
def test_samples_round_trip_and_nan_free(
    data: tuple[list[float], list[list[float | None]]], seq: int, dropped: int
) -> None:
    t, chans = data
    c = chans
    text = encode_samples(seq, t, c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], dropped)
    assert "NaN" not in text and "Infinity" not in text
    obj = json.loads(text)  # strict parse would choke on NaN anyway
    assert list(obj) == ["type", "seq", *SAMPLE_CHANNELS, "dropped"]
    msg = parse_server_message(text)
    assert isinstance(msg, SamplesMessage)
    assert msg.seq == seq and msg.dropped == dropped
    assert msg.t == pytest.approx(t, abs=1e-6)
    for name, col in zip(SAMPLE_CHANNELS[1:], chans, strict=True):
        got = getattr(msg, name)
        assert len(got) == len(t)
        for a, b in zip(got, col, strict=True):
            if b is None or not math.isfinite(b):
                assert a is None
            else:
                assert a == pytest.approx(b, abs=0.5e-4 + 1e-9)


def test_samples_from_numpy_and_no_reference() -> None:
    n = 20
    t = 10.0 + np.arange(n) * 1e-3
    th = np.linspace(0, 60, n)
    ref = np.full(n, np.nan)
    text = encode_samples(7, t, th, th, ref, None, ref, th, th, np.zeros(n), dropped=3)
    msg = parse_server_message(text)
    assert isinstance(msg, SamplesMessage)
    assert msg.theta_ref == [None] * n and msg.theta_upper == [None] * n
    assert msg.t[1] == pytest.approx(10.001)
    assert msg.theta_1[-1] == 60.0
    assert all(c in SAMPLE_CHANNELS for c in NULLABLE_CHANNELS)
    assert msg.type == "samples"


def test_samples_rejects_bad_batches() -> None:
    with pytest.raises(ValueError):
        encode_samples(0, [0.0, 1.0], [1.0], [1, 2], None, None, None, [1, 2], [1, 2], [0, 0])
    with pytest.raises(ValueError):
        encode_samples(0, [math.nan], [1], [1], None, None, None, [1], [1], [0])
    with pytest.raises(ValueError):  # model: channel lengths must match
        SamplesMessage(
            seq=0,
            t=[0.0],
            theta_1=[],
            theta_2=[0.0],
            theta_ref=[None],
            theta_upper=[None],
            theta_lower=[None],
            omega_1=[0.0],
            omega_2=[0.0],
            duty=[0.0],
        )


# ------------------------------------------------------------ other server messages


def test_server_messages_round_trip() -> None:
    msgs = [
        HelloMessage(rig="sim", gateway_version="0.1.0", auth="none"),
        StateMessage(
            t=12.5,
            rig_state="inactive",
            fault=FaultInfo(reason="e-stop", code="estop", t=12.0),
            master=1,
            mode="active-assisted",
            direction="left-to-right",
            pattern="bimanual",
            protocol=ProtocolStatus(
                status="running",
                protocol="training-1",
                phase_index=0,
                phase_count=2,
                task_index=3,
                task_count=7,
                attempt=1,
                step="task",
                countdown_s=41.2,
                last_score=72.5,
            ),
            loop=LoopHealth(ticks=12500, overruns=2, lateness_p99_ms=0.31),
        ),
        EventMessage(event="task_end", t=80.0, task_index=3, score=72.5, passed=True),
        EventMessage(event="beep", t=10.0),
        FaultMessage(reason="left handle beyond its range", code="position_limit", t=3.2),
        ErrorMessage(message="unknown message type", field="type"),
        PongMessage(id=7, t=1.0, server_t=2.0),
    ]
    for m in msgs:
        text = encode_message(m)
        assert "NaN" not in text
        back = parse_server_message(text)
        assert back == m and type(back) is type(m)
    hello = json.loads(encode_message(msgs[0]))
    assert hello["schema_version"] == SCHEMA_VERSION == 1
    fault = json.loads(encode_message(msgs[4]))
    assert {"type", "reason", "code", "t"} <= set(fault)
    err = json.loads(encode_message(msgs[5]))
    assert {"type", "message", "field"} <= set(err)


def test_server_models_refuse_nan() -> None:
    with pytest.raises(ValueError):
        FaultMessage(reason="x", code="y", t=math.nan)
    with pytest.raises(ValueError):
        StateMessage(t=0.0, rig_state="active", loop=LoopHealth(lateness_p99_ms=math.inf))


def test_json_schemas_export() -> None:
    schemas = json_schemas()
    assert schemas["schema_version"] == SCHEMA_VERSION
    json.dumps(schemas)  # serialisable for the front end's codegen


def test_documented_examples_parse() -> None:
    """Every JSON example in docs/websocket-protocol.md is valid."""
    import re
    from pathlib import Path

    doc = (Path(__file__).parents[3] / "docs" / "websocket-protocol.md").read_text()
    blocks = re.findall(r"```json\n(.*?)```", doc, re.S)
    assert len(blocks) >= 8
    for block in blocks:
        lines = block.strip().splitlines()
        if lines[0] == '{"type":"estop"}':  # the client examples, one per line
            for line in lines:
                parse_client_message(line)
        else:
            parse_server_message(block)
