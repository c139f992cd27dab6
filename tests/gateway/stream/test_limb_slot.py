"""limb_input off the gateway process's Python path (issue 14, performance).

The seqlocked slot on plain byte buffers (a torn read is never returned, the
newest input wins), across two real processes, in the interactive limb, and
end to end: a real websocket client drives the simulated limb of a deployed
gateway (websocket server in its own process) while the gateway process
handles no ``limb_input`` beyond the one that hands the limb to the browser.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from gateway.app import GatewayApp
from gateway.rig.sim.interactive import InteractiveLimb
from gateway.stream.limbslot import KIND_POSITION, KIND_VELOCITY, SLOT_BYTES, LimbSlot
from tests.gateway.stream.test_ws_server import make_options, make_settings, open_reader, started


# ------------------------------------------------------------------ the slot
def test_an_empty_slot_reads_count_zero_and_the_newest_input_wins() -> None:
    slot = LimbSlot(bytearray(SLOT_BYTES))
    assert slot.read() == (0, 0, 0.0)
    assert slot.write(KIND_VELOCITY, 0.5) == 1
    assert slot.write(KIND_POSITION, 0.25) == 2
    assert slot.write(KIND_VELOCITY, -0.125) == 3
    assert slot.read() == (3, KIND_VELOCITY, -0.125)
    assert struct.unpack_from("=Q", slot.buf, 0)[0] == 6  # even: stable


def test_a_write_in_progress_is_never_read() -> None:
    buf = bytearray(SLOT_BYTES)
    slot = LimbSlot(buf)
    slot.write(KIND_POSITION, 1.0)
    # A writer stopped half-way: seq odd, payload half new.
    struct.pack_into("=Q", buf, 0, 3)
    struct.pack_into("=Q", buf, 8, 2)
    assert slot.read() is None  # not (2, 1, 1.0): the caller keeps what it had
    # Finished: the new input, whole.
    struct.pack_into("=QQd", buf, 8, 2, KIND_VELOCITY, 2.0)
    struct.pack_into("=Q", buf, 0, 4)
    assert slot.read() == (2, KIND_VELOCITY, 2.0)


def test_a_write_between_the_two_sequence_reads_makes_the_reader_retry() -> None:
    buf = bytearray(SLOT_BYTES)
    slot = LimbSlot(buf)
    writer = LimbSlot(buf)
    slot.write(KIND_POSITION, 1.0)
    writer._count = 1
    cells = slot._q
    reads = {"n": 0}

    class WriteAfterPayload:
        """The payload read, then the other side writes before the second seq read."""

        def __getitem__(self, i: int) -> int:
            got = int(cells[i])
            reads["n"] += 1
            if i == 2 and reads["n"] == 3:
                writer.write(KIND_VELOCITY, 7.0)
            return got

    slot._q = WriteAfterPayload()
    assert slot.read() == (2, KIND_VELOCITY, 7.0)  # never (1, POSITION, 1.0) with seq 4
    assert reads["n"] > 4  # it did retry


def test_bad_writes_are_refused() -> None:
    slot = LimbSlot(bytearray(SLOT_BYTES))
    with pytest.raises(ValueError, match="kind"):
        slot.write(0, 1.0)
    with pytest.raises(ValueError, match="finite"):
        slot.write(KIND_VELOCITY, math.nan)
    with pytest.raises(ValueError, match="bytes"):
        LimbSlot(bytearray(8))


def _hammer(fd: int, n: int) -> None:
    slot = LimbSlot.attach(fd)
    for i in range(1, n + 1):
        # value and kind follow the count: a torn read would break the relation
        slot.write(KIND_POSITION if i % 2 else KIND_VELOCITY, float(i) * 0.5)


def test_another_process_writing_flat_out_never_gives_a_torn_read() -> None:
    slot = LimbSlot.create()
    assert slot.fd is not None
    n = 200_000
    ctx = mp.get_context("fork")
    proc = ctx.Process(target=_hammer, args=(slot.fd, n))
    proc.start()
    seen = 0
    reads = 0
    try:
        while seen < n:
            got = slot.read()
            reads += 1
            if got is None:
                continue
            count, kind, value = got
            assert count >= seen  # newer or the same, never older
            if count:
                assert value == count * 0.5
                assert kind == (KIND_POSITION if count % 2 else KIND_VELOCITY)
            seen = count
            if not proc.is_alive() and slot.read_count() == seen:
                break
    finally:
        proc.join(60)
    assert proc.exitcode == 0
    assert slot.read() == (n, KIND_VELOCITY, n * 0.5)
    slot.close()


# ------------------------------------------------------------ interactive limb
@dataclass(frozen=True)
class _Still:
    theta_1_rad: float = 0.0
    omega_1_rad_s: float = 0.0
    theta_2_rad: float = 0.0
    omega_2_rad_s: float = 0.0


def _run(limb: InteractiveLimb, ticks: int, t0: float = 0.0) -> float:
    state = _Still()
    t = t0
    for _ in range(ticks):
        t += 1e-3
        limb.torques(t, state)
    return t


def test_the_limb_follows_the_slot_and_a_rebase_drops_what_was_in_it() -> None:
    slot = LimbSlot(bytearray(SLOT_BYTES))
    slot.write(KIND_VELOCITY, 1.0)  # before attaching: old, ignored
    limb = InteractiveLimb()
    limb.attach_slot(slot)
    t = _run(limb, 100)
    assert limb.target_rad == pytest.approx(0.0, abs=1e-9)
    slot.write(KIND_POSITION, math.radians(30.0))
    t = _run(limb, 2000, t)
    assert limb.target_rad is not None and limb.target_rad > math.radians(20.0)
    # Written while the limb was not ticking (the virtual subject drove), then
    # handed over again: that input is from the last turn.
    slot.write(KIND_VELOCITY, 1.0)
    limb.rebase(None)
    t = _run(limb, 1000, t)
    moved = limb.target_rad
    assert moved is not None
    t = _run(limb, 200, t)
    assert limb.target_rad == pytest.approx(moved, abs=1e-6)
    # set_input and the slot: the newest wins.
    limb.set_input(velocity_rad_s=-0.5)
    slot.write(KIND_VELOCITY, 0.0)
    _run(limb, 200, t)
    assert limb.target_rad == pytest.approx(moved, abs=1e-6)


# ------------------------------------------------------------------ end to end
async def _drive(tmp_path: Path, **kw: Any) -> GatewayApp:
    gw = await started(GatewayApp(make_settings(tmp_path), make_options(**kw)))
    r = await open_reader(gw)

    async def moved_to(target: float) -> None:
        for _ in range(10):  # as a pointer sends: several inputs per move
            await r.send({"type": "limb_input", "position_deg": target})
        await r.wait_for(lambda m: m["type"] == "samples" and abs(m["theta_1"][-1] - target) < 3.0)

    try:
        await moved_to(20.0)
        await moved_to(10.0)
        mark = await r.send({"type": "limb_input", "position_deg": 5.0, "side": 2})
        err = await r.wait_for(lambda m: m["type"] == "error", after=mark)
        assert err["field"] == "side"  # left-to-right: side 1 is active; said by the gateway
        assert gw.engine.fault is None
        await r.close()
    except BaseException:
        await gw.stop()
        raise
    return gw


async def test_a_deployed_gateway_is_driven_through_shared_memory(tmp_path: Path) -> None:
    gw = await _drive(tmp_path, interactive=True)
    try:
        # Moving there twice took at least two inputs (the websocket process
        # coalesces what a client sends faster than every 18 ms).
        assert gw.limb_slot is not None and gw.limb_slot.read_count() >= 2
        # Only the refused input (wrong side) reached the gateway process.
        assert gw.server.commands["limb_input"] == 1  # type: ignore[union-attr]
    finally:
        await gw.stop()


async def test_the_first_limb_input_still_hands_the_limb_to_the_browser(
    tmp_path: Path,
) -> None:
    gw = await _drive(tmp_path / "a", interactive=False)  # the virtual subject drives
    try:
        assert gw._driver() == "browser"
        # The hand-over and the refused input; the others came through the slot.
        assert gw.server.commands["limb_input"] == 2  # type: ignore[union-attr]
    finally:
        await gw.stop()


async def test_with_the_slot_off_every_limb_input_reaches_the_gateway(tmp_path: Path) -> None:
    gw = await _drive(tmp_path, interactive=True, limb_slot=False)
    try:
        assert gw.limb_slot is None
        # At least one per move, and the refused one.
        assert gw.server.commands["limb_input"] >= 3  # type: ignore[union-attr]
    finally:
        await gw.stop()
