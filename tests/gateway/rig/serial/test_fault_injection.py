"""Fault injection over a real pty: the emulator runs as a subprocess, the
gateway side is SerialRig + TickEngine(DEVICE_CLOCKED) in this process, or a
subprocess (``python -m gateway.probe``) when it must be SIGSTOPped.

The machines are noisy shared VMs: limits that are not under test are set
generously (host comms 200 ms, firmware watchdog 100 ms) so descheduling cannot
trip them, injected stalls are many times longer than the limit under test, and
assertions are on states, latched reasons and counters, never on tight timing.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

from gateway.control.safety import FaultCode, SafetyLimits
from gateway.emulator.process import EmulatorProcess
from gateway.engine import DriveMode, Reset, TickEngine
from gateway.loop.scheduler import LoopMode
from gateway.probe import outputs_after_fault
from gateway.rig.serial.driver import SerialRig, SerialRigConfig
from tests.support.waiting import eventually

GENEROUS = SafetyLimits(comms_timeout_s=0.2)
CFG = SerialRigConfig(watchdog_s=0.1, backoff_initial_s=0.02, backoff_max_s=0.2)
# Where the host's comms timeout is not under test: a loaded 2-core machine (load
# average 12 seen) deschedules the 1 kHz loop for more than 200 ms. (The firmware
# watchdog cannot be raised past the protocol's 100 ms.)
AT_REST_LIMITS = SafetyLimits(comms_timeout_s=2.0)


@contextmanager
def engine_on(
    path: str,
    drive: DriveMode = DriveMode.COUPLED,
    limits: SafetyLimits = GENEROUS,
    cfg: SerialRigConfig = CFG,
) -> Iterator[tuple[TickEngine, SerialRig]]:
    rig = SerialRig(path, limits, cfg)
    rig.configure()  # before the engine: it reads rig.gear_ratios
    eng = TickEngine(rig, mode=LoopMode.DEVICE_CLOCKED, limits=limits, drive_mode=drive)
    eng.open()
    # SCHED_FIFO where allowed (root, rtprio); plain priority otherwise.
    eng.start(realtime=True)
    try:
        yield eng, rig
    finally:
        eng.close()
        assert eng.crash is None, eng.crash


def relay_closed(emu: EmulatorProcess) -> bool:
    st = emu.status()
    return bool(st["relay_closed"] and st["fault"] == "NONE")


def link_errors(c: dict[str, int]) -> int:
    return c["crc_errors"] + c["framing_errors"] + c["oversize"] + c["unknown_type"]


# --------------------------------------------------------------- smoke
def test_device_clocked_engine_runs_a_second_at_rest_one_command_per_frame() -> None:
    with (
        EmulatorProcess(["--seed", "2"]) as emu,
        engine_on(emu.path, DriveMode.ASSISTED, AT_REST_LIMITS) as (
            eng,
            rig,
        ),
    ):
        eventually(lambda: eng.ticks > 0, "first tick")
        ticks0 = eng.ticks

        def a_second_of_frames() -> bool:
            assert eng.fault is None, eng.fault
            return eng.ticks - ticks0 >= 1000

        eventually(a_second_of_frames, "a second of 1 kHz frames at rest", interval_s=0.05)
        running = emu.status()
        assert running["relay_closed"] and running["bridge_enabled"] and running["armed"]
        assert running["fault"] == "NONE"
        eng.stop()
        c = rig.link_counters()
        ticks = eng.ticks
        assert ticks - ticks0 >= 1000  # ≥ 1 s of 1 kHz frames, device-clocked
        assert eng.fault is None
        assert link_errors(c) == 0 and c["seq_gaps"] == 0 and c["disconnects"] == 0
        # one command answers each fresh frame, never more (+1: on stop, a
        # device-clocked engine sends the safe state at once)
        assert c["commands_sent"] - (ticks - c["stale_reads"]) in (0, 1), (c, ticks)
        # fresh frames consumed never exceed frames received; the stop's safe
        # state is the one command with no frame behind it
        assert c["commands_sent"] <= c["frames"] + 1, c
        time.sleep(0.05)
        st = emu.status()
        assert st["commands"] == c["commands_sent"]  # every command arrived, valid
        assert st["rx_crc_errors"] == st["rx_framing_errors"] == st["rx_seq_gaps"] == 0
        # the handles stayed at rest
        assert abs(st["theta_1_rad"]) < 1e-3 and abs(st["theta_2_rad"]) < 1e-3


# --------------------------------------------------------------- unplug
def test_unplug_latches_comms_fault_then_reconnects_and_waits_for_reset(
    tmp_path: Path,
) -> None:
    link = str(tmp_path / "rig")
    with EmulatorProcess(["--seed", "3"], link=link) as emu, engine_on(link) as (eng, rig):
        eventually(lambda: relay_closed(emu), "relay closed")
        since = emu.mark()
        emu.command("unplug")
        eventually(lambda: eng.fault is not None, "host fault")
        assert eng.fault is not None and eng.fault.code is FaultCode.COMMS
        assert not rig.connected and rig.link_counters()["disconnects"] >= 1
        # the firmware lost its host too: its own watchdog opened the relay
        ev = emu.wait_event("fault", since=since)
        assert ev["fault"] == "WATCHDOG" and ev["relay_closed_before"] is True
        st = emu.status()
        assert not st["relay_closed"] and not st["bridge_enabled"]
        assert st["outputs_on_while_latched"] == 0

        emu.command("replug")
        eventually(lambda: rig.connected and rig.link_counters()["reconnects"] >= 1, "reconnect")
        ticks = eng.ticks
        eventually(lambda: eng.ticks > ticks + 100, "fresh frames after reconnect")
        # reconnected, but the latched fault stays until the therapist resets
        assert eng.fault is not None and eng.fault.code is FaultCode.COMMS
        st = emu.status()
        assert st["hellos"] >= 2 and st["limits_loaded"] and not st["relay_closed"]
        eng.submit(Reset())
        eventually(lambda: eng.fault is None, "reset accepted")
        eventually(lambda: relay_closed(emu), "coupling resumed")
        assert outputs_after_fault(eng.ring) == 0


# --------------------------------------------------------------- noise
def test_garbage_and_flipped_bits_are_counted_and_the_link_survives() -> None:
    with EmulatorProcess(["--seed", "4"]) as emu, engine_on(emu.path) as (eng, rig):
        eventually(lambda: relay_closed(emu), "relay closed")
        before = rig.link_counters()
        for _ in range(10):
            emu.command("garbage 64")
            time.sleep(0.02)
        for _ in range(10):
            emu.command("flip 1")
            time.sleep(0.02)
        for _ in range(5):
            emu.command("rxflip 1")  # corrupt commands on their way to the firmware
            time.sleep(0.02)
        frames = rig.link_counters()["frames"]
        eventually(lambda: rig.link_counters()["frames"] > frames + 200, "frames after noise")
        c = rig.link_counters()
        assert link_errors(c) - link_errors(before) >= 20  # ≥ 1 per burst and per flip
        assert c["crc_errors"] > before["crc_errors"]
        assert c["seq_gaps"] > before["seq_gaps"]  # the frames those bytes belonged to
        assert c["connected"] == 1 and c["disconnects"] == 0
        assert eng.fault is None
        st = emu.status()
        assert st["fault"] == "NONE" and st["relay_closed"]
        assert st["rx_crc_errors"] + st["rx_framing_errors"] >= 5
        # the firmware reports its rx counters to the host in STATUS heartbeats
        eventually(
            lambda: (
                rig.link_counters()["firmware_rx_crc_errors"]
                + rig.link_counters()["firmware_rx_framing_errors"]
                >= 5
            ),
            "firmware rx counters in STATUS",
        )


def test_dropped_frames_are_counted_as_gaps_and_a_long_drop_latches_comms() -> None:
    with EmulatorProcess(["--seed", "5"]) as emu, engine_on(emu.path) as (eng, rig):
        eventually(lambda: relay_closed(emu), "relay closed")
        before = rig.link_counters()
        skipped = eng.stats.skipped
        for _ in range(20):
            emu.command("drop 1")
            time.sleep(0.02)
        eventually(lambda: emu.status()["dropped_frames"] == 20, "drops done")
        frames = rig.link_counters()["frames"]
        eventually(lambda: rig.link_counters()["frames"] > frames + 20, "frames after drops")
        c = rig.link_counters()
        assert c["lost_frames"] - before["lost_frames"] == 20
        assert c["seq_gaps"] - before["seq_gaps"] == 20
        assert eng.stats.skipped - skipped >= 20  # the engine saw the periods it missed
        assert link_errors(c) == 0 and eng.fault is None

        # frames stop for far longer than the comms limit → latched comms fault
        since = emu.mark()
        emu.command("drop 2000")
        eventually(lambda: eng.fault is not None, "comms fault")
        assert eng.fault is not None and eng.fault.code is FaultCode.COMMS
        assert "comms" in eng.fault.reason
        # the host withheld its commands meanwhile: the firmware tripped as well
        assert emu.wait_event("fault", since=since)["fault"] == "WATCHDOG"
        emu.command("clear")  # frames resume; the fault stays latched
        ticks = eng.ticks
        eventually(lambda: eng.ticks > ticks + 50, "frames resume")
        assert eng.fault.code is FaultCode.COMMS
        assert outputs_after_fault(eng.ring) == 0
        assert not emu.status()["relay_closed"]


# --------------------------------------------------------------- host stall
class Probe:
    """``python -m gateway.probe`` as a subprocess, JSON lines parsed."""

    def __init__(self, path: str, *args: str) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "gateway.probe", path, *args],
            stdout=subprocess.PIPE,
            text=True,
        )
        self.events: list[dict[str, Any]] = []
        self._t = threading.Thread(target=self._read, daemon=True)
        self._t.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.events.append(json.loads(line))

    def ready(self) -> bool:
        return self.event("ready") is not None

    def event(self, kind: str) -> dict[str, Any] | None:
        return next((e for e in self.events if e["event"] == kind), None)

    def finish(self) -> dict[str, Any]:
        if self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGCONT)
            self.proc.terminate()
        self.proc.wait(10)
        self._t.join(5)
        report = self.event("report")
        assert report is not None, self.events
        return report


def test_gateway_stalled_by_sigstop_trips_the_firmware_watchdog_within_5_ms() -> None:
    stall_s = 0.05  # 10× the 5 ms watchdog under test
    with EmulatorProcess(["--seed", "6"]) as emu:
        # The watchdog is the protocol default, 5 ms; the host's own comms
        # check is not under test and must not fire on VM noise first.
        attempts = 0
        for _ in range(5):
            attempts += 1
            probe = Probe(emu.path, "--seconds", "0", "--drive", "coupled",
                          "--comms-timeout-ms", "500", "--watchdog-ms", "5")  # fmt: skip
            try:
                eventually(probe.ready, "probe ready")
                eventually(
                    lambda: relay_closed(emu) or emu.status()["fault"] != "NONE",
                    "relay closed or a firmware fault",
                )
                pre = emu.status()
                if not (pre["relay_closed"] and pre["armed"] and pre["fault"] == "NONE"):
                    continue  # VM noise tripped the 5 ms watchdog before the stall: retry
                since = emu.mark()
                t_stop = time.monotonic()  # CLOCK_MONOTONIC: the emulator's wall_s clock
                os.kill(probe.proc.pid, signal.SIGSTOP)
                time.sleep(stall_s)
                os.kill(probe.proc.pid, signal.SIGCONT)
                ev = emu.wait_event("fault", since=since)
                time.sleep(0.2)  # the woken gateway sees the latched status
                post = emu.status()
            finally:
                report = probe.finish()
            if ev["wall_s"] < t_stop:
                continue  # tripped by VM noise just before the stall: retry
            break
        else:
            pytest.fail("the 5 ms watchdog kept tripping on VM noise before the stall")
        # The emulator opened its relay 5 firmware-ms after the last command.
        assert ev["fault"] == "WATCHDOG" and ev["tick"] > pre["tick"]
        assert ev["ms_since_last_command"] <= 5 and ev["watchdog_ms"] == 5
        assert ev["relay_closed_before"] is True and ev["bridge_enabled_before"] is True
        assert ev["wall_ms_since_last_command"] is not None  # logged, not asserted tight
        # ... and stays safe: latched, outputs off, nothing applied since
        assert post["fault"] == "WATCHDOG" and not post["relay_closed"]
        assert not post["bridge_enabled"] and post["rig_output_bits"] == 0
        assert post["outputs_on_while_latched"] == 0
        # The gateway, once resumed, latched the firmware's fault and sent only
        # the safe state afterwards.
        assert report["fault"] == "firmware", report
        assert report["outputs_after_fault"] == 0
        assert report["crash"] is None
        print(f"SIGSTOP test: {attempts} attempt(s); trip {ev}")


# --------------------------------------------------------------- firmware latch
def test_hardware_estop_latches_both_sides_and_reset_clears_the_firmware_latch() -> None:
    with EmulatorProcess(["--seed", "7"]) as emu, engine_on(emu.path) as (eng, rig):
        eventually(lambda: relay_closed(emu), "relay closed")
        emu.command("estop on")
        eventually(lambda: eng.fault is not None, "host fault")
        assert eng.fault is not None and eng.fault.code is FaultCode.ESTOP
        st = emu.status()
        assert st["fault"] == "ESTOP_BUTTON" and not st["relay_closed"]
        eng.submit(Reset())  # refused: the button is still pressed
        eventually(lambda: any(e.kind == "reset_refused" for e in eng.events), "refusal")
        emu.command("estop off")
        eng.submit(Reset())
        # the supervisor sends CLEAR_FAULT in the safe state until the firmware
        # latch clears, then the loop closes the relay again (COUPLED)
        eventually(lambda: eng.fault is None and relay_closed(emu), "both cleared")
        assert emu.of_kind("cleared")[-1]["fault"] == "ESTOP_BUTTON"
        assert rig.firmware_fault.name == "NONE"
        assert outputs_after_fault(eng.ring) == 0
