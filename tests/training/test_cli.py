"""``python -m training`` via subprocess (SPEC §7 metrics, §5 reference)."""

from __future__ import annotations

import csv
import io
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.training.test_metrics import TASK_METRIC_KEYS
from training.cli import main
from training.reference import generate_reference
from training.schemas import TaskParameters

ROOT = Path(__file__).resolve().parents[2]


def run_in_process(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = main(list(args))
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "training", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )


def write_task_csv(
    path: Path,
    offset_deg: float = 0.0,
    band: bool = False,
    torques: bool = False,
    extra: bool = True,
    params: TaskParameters | None = None,
) -> None:
    ref = generate_reference(params or TaskParameters(duration_s=60.0), rate_hz=100.0)
    deg = ref.to_degrees()
    cols: dict[str, np.ndarray] = {
        "t_s": ref.t_s,
        "theta_ref_deg": deg["theta_ref_deg"],
        "omega_ref_dps": deg["omega_ref_dps"],
        "theta_1_deg": deg["theta_ref_deg"] + offset_deg,
        "theta_2_deg": deg["theta_ref_deg"] + offset_deg,
        "omega_1_dps": deg["omega_ref_dps"],
        "omega_2_dps": deg["omega_ref_dps"],
    }
    if band:
        cols["theta_upper_deg"] = deg["theta_upper_deg"]
        cols["theta_lower_deg"] = deg["theta_lower_deg"]
    if torques:
        n = len(ref)
        cols["torque_out_nm"] = np.linspace(0.0, 1.0, n)
        cols["torque_in_nm"] = 0.5 + 1.6 * cols["torque_out_nm"]
    if extra:
        cols["loop_current_a"] = np.zeros(len(ref))
        cols["note"] = np.zeros(len(ref))
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        names = list(cols)
        w.writerow(names)
        for row in zip(*(cols[n] for n in names), strict=True):
            w.writerow([repr(float(x)) for x in row])


METRIC_KEYS = set(TASK_METRIC_KEYS)


def test_metrics_on_reference_scores_100(tmp_path: Path) -> None:
    f = tmp_path / "task.csv"
    write_task_csv(f)
    res = run_cli("metrics", str(f), "--band-width", "4")
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert set(out) >= METRIC_KEYS
    assert out["score"] == pytest.approx(100.0)
    assert out["measured_side"] == 2
    assert "force_sensing_coefficient" not in out


def test_metrics_band_from_columns_and_offset(tmp_path: Path) -> None:
    f = tmp_path / "task.csv"
    write_task_csv(f, offset_deg=8.0 / 3.0, band=True, torques=True)  # 2d/3 with d = 4
    res = run_cli("metrics", str(f), "--measured-side", "1")
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["score"] == pytest.approx(60.0, abs=1e-6)
    assert out["theta_bar_deg"] == pytest.approx(8 / 3 - 2, rel=1e-6)
    assert out["band_width_deg"] == pytest.approx(4.0)
    assert out["force_sensing_coefficient"] == pytest.approx(1.6)
    assert out["measured_side"] == 1


@pytest.mark.parametrize(
    ("mutate", "needle"),
    [
        ("nan", "NaN"),
        ("missing", "missing column"),
        ("text", "not a number"),
        ("time", "strictly increasing"),
        ("empty", "no data rows"),
    ],
)
def test_metrics_bad_input_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], mutate: str, needle: str
) -> None:
    f = tmp_path / "task.csv"
    write_task_csv(f, extra=False)
    lines = f.read_text().splitlines()
    if mutate == "nan":
        parts = lines[5].split(",")
        parts[3] = "nan"
        lines[5] = ",".join(parts)
    elif mutate == "missing":
        lines = [",".join(line.split(",")[:-1]) for line in lines]
    elif mutate == "text":
        parts = lines[5].split(",")
        parts[2] = "abc"
        lines[5] = ",".join(parts)
    elif mutate == "time":
        lines[6] = lines[5]
    elif mutate == "empty":
        lines = lines[:1]
    f.write_text("\n".join(lines) + "\n")
    code, out, err = run_in_process(capsys, "metrics", str(f), "--band-width", "4")
    assert code == 2
    assert out == ""
    assert len(err.strip().splitlines()) == 1
    assert needle in err


def test_metrics_recording_torque_columns(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The recording layout: torque_1_nm/torque_2_nm by terminal, NaN when not fitted."""
    f = tmp_path / "task.csv"
    write_task_csv(f, extra=False)
    lines = f.read_text().splitlines()
    n = len(lines) - 1
    t2 = np.linspace(0.0, 1.0, n)
    t1 = 0.2 + 1.5 * t2
    rows = [lines[0] + ",torque_1_nm,torque_2_nm,loop_current_a,e_sup_v"]
    rows += [
        f"{line},{float(a)!r},{float(b)!r},1.0,0.5"
        for line, a, b in zip(lines[1:], t1, t2, strict=True)
    ]
    f.write_text("\n".join(rows) + "\n")
    code, out, err = run_in_process(capsys, "metrics", str(f), "--band-width", "4")
    assert code == 0, err
    d = json.loads(out)
    assert d["force_sensing_coefficient"] == pytest.approx(1.5)
    assert d["eta_e_pct"] is not None and d["eta_sys_pct"] is not None
    # master is side 1 when side 2 is measured; swapping sides inverts the regression
    code, out, _ = run_in_process(
        capsys, "metrics", str(f), "--band-width", "4", "--measured-side", "1"
    )
    assert json.loads(out)["force_sensing_coefficient"] == pytest.approx(1 / 1.5)
    # all-NaN torque columns mean "no transducer": the torque keys are absent
    rows = [lines[0] + ",torque_1_nm,torque_2_nm"] + [f"{line},nan,nan" for line in lines[1:]]
    f.write_text("\n".join(rows) + "\n")
    code, out, _ = run_in_process(capsys, "metrics", str(f), "--band-width", "4")
    assert code == 0 and "force_sensing_coefficient" not in json.loads(out)


def test_metrics_errors_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "task.csv"
    write_task_csv(f)
    for args, needle in [
        ((str(f),), "band width unknown"),
        ((str(f), "--band-width", "0"), "band width"),
        ((str(f), "--band-width", "-1"), "band width"),
        ((str(tmp_path / "nope.csv"), "--band-width", "4"), "cannot read"),
        ((str(f), "--band-width", "4", "--measured-side", "3"), "invalid choice"),
    ]:
        code, _, err = run_in_process(capsys, "metrics", *args)
        assert code == 2, args
        assert len(err.strip().splitlines()) == 1, err
        assert needle in err
    # one real process, to pin the exit status and stderr of `python -m training`
    res = run_cli("metrics", str(f))
    assert res.returncode == 2
    assert res.stderr.strip() == (
        "error: band width unknown: pass --band-width or include theta_upper_deg/theta_lower_deg"
    )


def test_reference_json_summary() -> None:
    res = run_cli(
        "reference", "--speed", "8", "--peaks", "60,75,50", "--duration", "70", "--band-width", "4"
    )
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["n_samples"] == 70_000
    assert out["theta_ref_max_deg"] == pytest.approx(75.0)
    assert out["dwell_s"] == pytest.approx(3.625)
    assert out["omega_ref_max_dps"] == pytest.approx(8.0)
    assert out["alpha_max_deg"] == pytest.approx(math.degrees(math.atan(math.radians(8.0))))


def test_reference_csv() -> None:
    res = run_cli("reference", "--peaks", "30", "--duration", "12", "--csv", "--rate", "100")
    assert res.returncode == 0, res.stderr
    rows = list(csv.reader(io.StringIO(res.stdout)))
    assert rows[0] == [
        "t_s",
        "theta_ref_deg",
        "omega_ref_dps",
        "theta_upper_deg",
        "theta_lower_deg",
        "alpha_deg",
    ]
    data = np.array(rows[1:], dtype=float)
    assert data.shape == (1200, 6)
    np.testing.assert_allclose(data[:, 3] - data[:, 4], 4.0)
    assert data[:, 1].max() == pytest.approx(30.0)


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (("--speed", "0"), "speed_dps"),
        (("--speed", "-3"), "speed_dps"),
        (("--band-width", "0"), "band_width_deg"),
        (("--duration", "10"), "too short"),
        (("--peaks", "60,x"), "--peaks"),
        (("--rom", "0,70"), "range of motion"),
        (("--bogus",), "unrecognized"),
    ],
)
def test_reference_bad_input_exit_2(
    capsys: pytest.CaptureFixture[str], args: tuple[str, ...], needle: str
) -> None:
    code, out, err = run_in_process(capsys, "reference", *args)
    assert code == 2
    assert out == ""
    assert len(err.strip().splitlines()) == 1, err
    assert needle in err


def test_reference_bad_input_subprocess() -> None:
    res = run_cli("reference", "--speed", "0")
    assert res.returncode == 2
    assert res.stderr.count("\n") == 1 and "speed_dps" in res.stderr


def test_protocol_command_in_process(tmp_path: Path) -> None:
    buf = io.StringIO()
    assert main(["protocol"], out=buf) == 0
    assert json.loads(buf.getvalue()) == [
        "adaptive-demo",
        "quick-demo",
        "training-1",
        "training-2",
        "training-3",
    ]
    buf = io.StringIO()
    assert main(["protocol", "quick-demo", "--plan"], out=buf) == 0
    plan = json.loads(buf.getvalue())
    assert [s["kind"] for s in plan] == ["practice", "rest", "task", "rest", "task"]
    bad = tmp_path / "p.json"
    bad.write_text('{"name": "x", "phases": []}')
    assert main(["protocol", "--validate", str(bad)], out=io.StringIO()) == 2
