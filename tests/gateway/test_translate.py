"""Engine events → websocket messages (gateway/translate.py), without an engine or a socket."""

from __future__ import annotations

from contracts.ws import EventMessage, FaultMessage
from gateway.engine import EngineEvent
from gateway.translate import EventTranslator, comms_counters


def fault(tick: int, code: str, *, later: bool = False) -> EngineEvent:
    data: dict[str, object] = {"reason": code, "code": code, "detail": "x"}
    if later:
        data["while_latched"] = True
    return EngineEvent("fault", tick, 0.0, data)


def test_a_fault_is_sent_kept_and_later_ones_are_added_until_a_reset() -> None:
    tr = EventTranslator(dt_s=1e-3)
    first = tr.translate(fault(1000, "position"))
    assert first.state_changed and first.log is not None and first.log[0] == "warning"
    (msg,) = first.messages
    assert isinstance(msg, FaultMessage) and msg.t == 1.0 and not msg.while_latched
    later = tr.translate(fault(1500, "comms", later=True))
    assert isinstance(later.messages[0], FaultMessage) and later.messages[0].while_latched
    assert [f.code for f in tr.faults] == ["position", "comms"]
    # state.fault keeps the latched one's engine time, not the supervisor's stamp.
    assert tr.state_fault("position", "position", 99.0, "").t == 1.0
    reset = tr.translate(EngineEvent("reset_accepted", 2000, 0.0))
    assert reset.state_changed and tr.faults == [] and tr.fault_t is None
    assert isinstance(reset.messages[0], EventMessage) and reset.messages[0].message == "accepted"
    assert tr.state_fault("r", "c", 3.0, "").t == 3.0


def test_a_refused_reset_is_said_and_changes_no_state() -> None:
    refused = EngineEvent("reset_refused", 5, 0.0, {"reason": "moving"})
    out = EventTranslator(1e-3).translate(refused)
    assert not out.state_changed
    (msg,) = out.messages
    assert isinstance(msg, EventMessage) and msg.message == "refused: moving"


def test_link_counters_become_comms_with_the_drivers_names() -> None:
    assert comms_counters(None).model_dump() == comms_counters({}).model_dump()
    c = comms_counters({"lost_frames": 3, "crc_errors": 2, "connected": True, "seq_gaps": -1})
    assert c.frames_lost == 3 and c.crc_errors == 2 and c.seq_gaps == 0
