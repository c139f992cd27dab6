"""Lab Streaming Layer outlets (gateway/lsl.py), read back with pylsl inlets.

The streams are only ever opened inside an isolated network namespace
(``unshare -n``, loopback up) with an LSL configuration that keeps discovery on
the machine (no multicast addresses, KnownPeers = 127.0.0.1, ResolveScope =
machine): nothing of a test leaves this host. Where the namespace cannot be made
the test skips with the reason, and fails under CI=true.
"""

from __future__ import annotations

import itertools
import json
import logging
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from gateway.app import AppOptions, GatewayApp
from gateway.settings import GatewaySettings
from tests.support.waiting import eventually_async

REPO = Path(__file__).resolve().parents[2]

#: Discovery on this machine only: no multicast group at any scope, unicast
#: queries to loopback, no IPv6 (bench/bench_lsl.py and the docs use it too).
LSL_CONFIG = REPO / "tests" / "gateway" / "lsl_api.cfg"


def namespace_prefix() -> list[str]:
    """The command prefix that runs a command in a new network namespace with
    loopback up, or skip (fail in CI) with the reason it cannot be made."""
    problem = None
    unshare, ip = shutil.which("unshare"), shutil.which("ip")
    prefix: list[str] = []
    if unshare is None or ip is None:
        problem = "unshare (util-linux) and ip (iproute2) are needed for a network namespace"
    else:
        for candidate in ([unshare, "-n"], [unshare, "-rn"], ["sudo", "-n", unshare, "-n"]):
            probe = subprocess.run(
                [*candidate, ip, "link", "set", "lo", "up"], capture_output=True, timeout=30
            )
            if probe.returncode == 0:
                prefix = candidate
                break
            problem = f"{' '.join(candidate)}: {probe.stderr.decode().strip() or probe.returncode}"
    if not prefix:
        reason = f"cannot make an isolated network namespace for LSL: {problem}"
        if os.environ.get("CI") == "true":
            pytest.fail(reason, pytrace=False)
        pytest.skip(reason)
    return [*prefix, "sh", "-c", f'{ip} link set lo up && exec "$@"', "lsl-netns"]


@pytest.fixture(scope="module")
def probe(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """One gateway run with LSL on, read by pylsl inlets, inside the namespace."""
    tmp = tmp_path_factory.mktemp("lsl")
    env = {**os.environ, "LSLAPICFG": str(LSL_CONFIG), "PYTHONPATH": str(REPO)}
    cmd = [*namespace_prefix(), sys.executable, "-m", "tests.gateway.lsl_probe", str(tmp)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=180, cwd=REPO, env=env)
    assert done.returncode == 0, done.stderr[-4000:]
    result: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    return result


pytestmark = [pytest.mark.processes, pytest.mark.timeout(240)]


def test_mocap_stream_describes_its_channels_and_the_rig(probe: dict[str, Any]) -> None:
    mocap = probe["meta"]["mocap"]
    assert mocap["type"] == "MoCap" and mocap["nominal_srate"] == 1000.0
    assert mocap["source_id"] == "duet:probe-rig:mocap"  # stable: no pid, no time
    assert (mocap["rig"], mocap["subject"], mocap["session"]) == ("probe-rig", "S-0042", "ses-01")
    chans = {c["label"]: c for c in mocap["channels"]}
    assert mocap["channel_count"] == len(mocap["channels"]) == len(probe["mocap_first"])
    for name in ("theta_1", "theta_2", "theta_ref", "band_upper", "band_lower"):
        assert chans[name]["unit"] == "deg" and chans[name]["type"]
    for name in ("omega_1", "omega_2", "omega_ref"):
        assert chans[name]["unit"] == "deg/s"
    # The default simulator has no torque transducers: no torque channels.
    assert "torque_1" not in chans
    markers = probe["meta"]["markers"]
    assert markers["type"] == "Markers" and markers["nominal_srate"] == 0.0
    assert markers["channel_count"] == 1 and markers["source_id"] == "duet:probe-rig:markers"


def test_mocap_rate_and_timestamps(probe: dict[str, Any]) -> None:
    stamps, ticks = probe["mocap_stamps"], probe["mocap_ticks"]
    assert all(b > a for a, b in itertools.pairwise(stamps)), "not monotonic"
    assert all(b == a + 1 for a, b in itertools.pairwise(ticks)), "ticks lost"
    # ≥ 990 samples per second over 10 s of LSL time. The stream carries every
    # tick (above); on an overloaded machine the self-clocked loop itself skips
    # releases (counted, never replayed: gateway.loop.scheduler) and those ticks
    # never exist to be sent, so the bar is 990/s less the loop's own skips in
    # that window.
    start = stamps[0] + 2.0  # past the inlet's own start-up in the same process
    end = start + 10.0
    in_window = sum(1 for s in stamps if start <= s < end)
    assert stamps[-1] >= end, f"only {stamps[-1] - stamps[0]:.1f} s of samples"
    skips = probe["engine_skips"]
    skipped = max(n for t, n in skips if t <= end + 0.05) - max(
        [n for t, n in skips if t <= start - 0.05] or [0]
    )
    assert in_window >= 9900 - skipped, (
        f"{in_window / 10.0:.0f} samples/s; the loop skipped {skipped} ticks in those 10 s"
    )


def test_every_protocol_event_is_a_marker_at_its_tick(probe: dict[str, Any]) -> None:
    markers, stamps = probe["markers"], probe["marker_stamps"]
    stamp_of_tick = dict(zip(probe["mocap_ticks"], probe["mocap_stamps"], strict=True))
    seen = [(m["type"], m.get("event"), m["tick"]) for m in markers]
    dt = probe["dt_s"]
    expected = [(e["type"], e.get("event"), round(e["t"] / dt)) for e in probe["ws_events"]]
    kinds = {e[1] or e[0] for e in expected}
    assert {"task_start", "task_end", "beep", "score", "fault", "reset", "estop"} <= kinds
    assert seen == expected  # the same events, in the same order, nothing added
    start = next(m for m in markers if m.get("event") == "task_start")
    assert {"phase_index", "task_index", "attempt"} <= set(start)
    for marker, stamp in zip(markers, stamps, strict=True):
        tick_stamp = stamp_of_tick[marker["tick"]]
        assert abs(stamp - tick_stamp) <= 0.050, (marker, stamp - tick_stamp)
    assert abs(probe["clock_offset_s"]) < 0.001  # both are CLOCK_MONOTONIC on Linux


# ----------------------------------------------------------------- bad input
async def test_liblsl_that_cannot_start_warns_once_and_the_gateway_runs_on(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """No namespace needed: no outlet is ever made."""

    def broken() -> Any:
        raise RuntimeError("LSL binary library file was not found")

    caplog.set_level(logging.WARNING, logger="gateway.lsl")
    settings = GatewaySettings.standalone(tmp_path / "outbox")
    app = GatewayApp(settings, AppOptions(port=0, lsl=True))
    assert app.lsl is not None
    app.lsl._load = broken
    await app.start()
    try:
        await eventually_async(lambda: app.lsl is not None and app.lsl.error, "the warning")
        ticks = app.engine.ticks
        await eventually_async(lambda: app.engine.ticks > ticks + 100, "ticks")  # runs on
        app.lsl.marker({"event": "beep"}, 1)  # dropped, never queued
        assert not app.lsl._markers
    finally:
        await app.stop()

    warnings = [r for r in caplog.records if r.name == "gateway.lsl"]
    assert len(warnings) == 1 and "liblsl cannot start" in warnings[0].getMessage()
    assert "runs on without LSL" in warnings[0].getMessage()
