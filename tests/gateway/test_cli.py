"""``python -m gateway`` command line: dispatch, JSON output, exit code 2 on bad input."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from gateway.cli import main

#: One entry per SPEC §3 row (e-stop by each source, firmware fault and watchdog bits).
SPEC_LIMITS = (
    "position",
    "current",
    "acceleration",
    "gap",
    "comms",
    "estop_ui",
    "estop_keyboard",
    "estop_hardware",
    "firmware_fault",
    "firmware_watchdog",
)


@pytest.mark.parametrize(
    "argv",
    [
        ["--rig", "bogus"],
        ["--rig", "serial:"],
        ["--duration", "-1"],
        ["--seed", "one"],
        ["experiment", "no-such-experiment"],
        ["bench", "--ticks", "0"],
        ["frobnicate"],
    ],
)
def test_bad_arguments_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert "error:" in capsys.readouterr().err


def test_a_serial_rig_that_cannot_be_opened_is_a_clear_error(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.chdir(tmp_path)  # no .env, outbox under tmp
    monkeypatch.setenv("DUET_ENV", "development")
    monkeypatch.setenv("DUET_GATEWAY_OUTBOX", str(tmp_path / "outbox"))
    missing = tmp_path / "no-such-tty"
    assert main(["--rig", f"serial:{missing}", "--ws-port", "0", "--duration", "0.1"]) == 2
    err = capsys.readouterr().err
    assert "python -m gateway: error:" in err and str(missing) in err


def test_experiment_list_and_safety_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["experiment", "list", "--json"]) == 0
    names = json.loads(capsys.readouterr().out)["experiments"]
    assert "safety" in names
    assert main(["experiment", "safety", "--json"]) == 0
    out = capsys.readouterr().out
    result = json.loads(out)  # exactly one JSON object on stdout
    assert out.count("\n") == 1
    rows = {r["name"]: r for r in result["limits"]}
    for name in SPEC_LIMITS:
        assert rows[name]["ticks_to_trip"] == 1, rows[name]
        assert rows[name]["handles_free"] is True
    assert result["all_within_one_tick"] is True


def test_bench_json_keys(capsys: pytest.CaptureFixture[str]) -> None:
    # Tiny run: checks the shape only; timing figures are never asserted.
    argv = ["--no-realtime", "bench", "--json", "--ticks", "300", "--lateness-ticks", "60"]
    assert main(argv) == 0
    result = json.loads(capsys.readouterr().out)
    for key in ("ticks_per_second", "tick_cpu_p50_us", "tick_cpu_p99_us", "lateness_ratio"):
        assert isinstance(result[key], float), key
    assert result["detail"]["fault"] is None


def test_run_sim_for_a_short_while(tmp_path: Path) -> None:
    # Without a command the gateway runs: engine, runner and websocket (issue 15 item 4).
    env = {
        **os.environ,
        "DUET_ENV": "development",
        "DUET_GATEWAY_OUTBOX": str(tmp_path / "ob"),
        "PYTHONPATH": str(Path(__file__).resolve().parents[2]),
    }
    env.pop("DUET_BACKEND_URL", None)
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "gateway",
            "--rig",
            "sim",
            "--ws-port",
            "0",
            "--duration",
            "0.5",
            "--no-realtime",
        ],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr
    assert "gateway up: rig=sim" in proc.stderr and "gateway stopped" in proc.stderr
