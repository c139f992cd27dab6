"""Researcher command line: ``python -m training {metrics,reference,protocol,adapt}``.

This is the only module of :mod:`training` that does I/O (reads CSV/JSON files,
prints). Errors print one line on stderr and exit with status 2.

    python -m training metrics FILE.csv [--band-width D] [--measured-side 1|2]
    python -m training reference --speed 8 --peaks 60,75,50 --duration 70 \\
        --band-width 4 [--csv]
    python -m training protocol NAME [--plan]      # built-in template as JSON
    python -m training protocol --validate FILE.json
    python -m training adapt EXPORT [--json]   # session ZIP, its folder, or adjustments.csv

``adapt`` exits 1 when a stored adaptation step does not re-compute.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn, TextIO

import numpy as np
import numpy.typing as npt
from pydantic import ValidationError

from .adjustment_table import RowCheck, check_row, loads_rows
from .metrics import TorqueChannels, compute_task_metrics
from .protocol import TEMPLATES, expand_protocol, get_template, validate_protocol
from .reference import generate_reference
from .schemas import TaskParameters

__all__ = ["main"]

REQUIRED_COLUMNS: tuple[str, ...] = (
    "t_s",
    "theta_ref_deg",
    "omega_ref_dps",
    "theta_1_deg",
    "theta_2_deg",
    "omega_1_dps",
    "omega_2_dps",
)
BAND_COLUMNS: tuple[str, str] = ("theta_upper_deg", "theta_lower_deg")
#: Optional channels: master/slave torques by role or by terminal (the
#: recording's torque_1_nm/torque_2_nm, NaN when no transducer is fitted),
#: loop current, and the supplementary voltage (e_sup_v, else duty × 12 V).
TORQUE_COLUMNS: tuple[str, ...] = (
    "torque_in_nm",
    "torque_out_nm",
    "torque_1_nm",
    "torque_2_nm",
    "loop_current_a",
    "current_a",
    "duty",
    "e_sup_v",
)


class CliError(Exception):
    """A user-facing error: printed as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def _one_line(exc: BaseException) -> str:
    if isinstance(exc, ValidationError):
        parts = []
        for e in exc.errors():
            loc = ".".join(str(x) for x in e["loc"]) or "value"
            msg = str(e["msg"]).removeprefix("Value error, ")
            parts.append(msg if loc == "value" else f"{loc}: {msg}")
        return "invalid parameters: " + "; ".join(parts)
    return " ".join(str(exc).split())


def _read_csv(path: str) -> dict[str, npt.NDArray[np.float64]]:
    try:
        fh = open(path, newline="", encoding="utf-8")  # noqa: SIM115 - closed below
    except OSError as exc:
        raise CliError(f"cannot read {path}: {exc.strerror or exc}") from None
    with fh:
        reader = csv.reader(fh)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise CliError(f"{path}: empty file (no header)") from None
        missing = [c for c in REQUIRED_COLUMNS if c not in header]
        if missing:
            raise CliError(f"{path}: missing column(s): {', '.join(missing)}")
        wanted = [c for c in (*REQUIRED_COLUMNS, *BAND_COLUMNS, *TORQUE_COLUMNS) if c in header]
        idx = {c: header.index(c) for c in wanted}
        cols: dict[str, list[float]] = {c: [] for c in wanted}
        for line_no, row in enumerate(reader, start=2):
            if not row or all(not cell.strip() for cell in row):
                continue
            for c, i in idx.items():
                try:
                    cols[c].append(float(row[i]))
                except (ValueError, IndexError):
                    cell = row[i] if i < len(row) else "<missing>"
                    msg = f"{path}: line {line_no}, column {c}: not a number: {cell!r}"
                    raise CliError(msg) from None
    if not cols["t_s"]:
        raise CliError(f"{path}: no data rows")
    return {c: np.asarray(v, dtype=np.float64) for c, v in cols.items()}


def _band_width_deg(cols: dict[str, npt.NDArray[np.float64]], given: float | None) -> float:
    if given is not None:
        return given
    if all(c in cols for c in BAND_COLUMNS):
        width = cols["theta_upper_deg"] - cols["theta_lower_deg"]
        if not np.isfinite(width).all():
            raise CliError("band columns contain NaN or infinite values")
        d = float(np.mean(width))
        if not d > 0:
            raise CliError(f"band width from theta_upper_deg - theta_lower_deg is {d:g}, not > 0")
        if float(np.max(np.abs(width - d))) > 1e-6 * max(1.0, d):
            raise CliError("band width (theta_upper_deg - theta_lower_deg) is not constant")
        return d
    raise CliError(
        "band width unknown: pass --band-width or include theta_upper_deg/theta_lower_deg"
    )


def _present(cols: dict[str, npt.NDArray[np.float64]], name: str) -> bool:
    """A column counts when it exists and is not entirely NaN (no transducer)."""
    return name in cols and not bool(np.isnan(cols[name]).all())


def _torques(cols: dict[str, npt.NDArray[np.float64]], measured_side: int) -> TorqueChannels | None:
    if _present(cols, "torque_in_nm") and _present(cols, "torque_out_nm"):
        t_in, t_out = cols["torque_in_nm"], cols["torque_out_nm"]
    elif _present(cols, "torque_1_nm") and _present(cols, "torque_2_nm"):
        master = "torque_1_nm" if measured_side == 2 else "torque_2_nm"
        slave = "torque_2_nm" if measured_side == 2 else "torque_1_nm"
        t_in, t_out = cols[master], cols[slave]
    else:
        return None
    current = next((cols[c] for c in ("loop_current_a", "current_a") if _present(cols, c)), None)
    return TorqueChannels(
        torque_in_nm=t_in,
        torque_out_nm=t_out,
        current_a=current,
        duty=cols["duty"] if _present(cols, "duty") else None,
        e_sup_v=cols["e_sup_v"] if _present(cols, "e_sup_v") else None,
    )


def _cmd_metrics(args: argparse.Namespace, out: TextIO) -> None:
    cols = _read_csv(args.file)
    d_deg = _band_width_deg(cols, args.band_width)
    if not (math.isfinite(d_deg) and d_deg > 0):
        raise CliError(f"band width must be positive, got {d_deg:g}")
    rad = np.deg2rad
    torques = _torques(cols, args.measured_side)
    m = compute_task_metrics(
        cols["t_s"],
        rad(cols["theta_ref_deg"]),
        rad(cols["omega_ref_dps"]),
        rad(cols["theta_1_deg"]),
        rad(cols["theta_2_deg"]),
        rad(cols["omega_1_dps"]),
        rad(cols["omega_2_dps"]),
        float(rad(d_deg)),
        measured_side=args.measured_side,
        torques=torques,
    )
    out.write(json.dumps(m.to_dict(), allow_nan=False) + "\n")


def _parse_peaks(text: str) -> list[float]:
    try:
        return [float(p) for p in text.split(",") if p.strip()]
    except ValueError:
        raise CliError(f"--peaks must be comma-separated numbers, got {text!r}") from None


def _cmd_reference(args: argparse.Namespace, out: TextIO) -> None:
    params = TaskParameters(
        speed_dps=args.speed,
        peaks_deg=_parse_peaks(args.peaks),
        band_width_deg=args.band_width,
        base_angle_deg=args.base_angle,
        duration_s=args.duration,
        lead_in_s=args.lead_in,
        min_dwell_s=args.min_dwell,
        corner_blend_s=args.corner_blend,
    )
    if args.rom is not None:
        bounds = _parse_peaks(args.rom)
        if len(bounds) != 2:
            raise CliError(f"--rom must be MIN,MAX in degrees, got {args.rom!r}")
        params.check_rom(bounds[0], bounds[1])
    ref = generate_reference(params, rate_hz=args.rate)
    deg = ref.to_degrees()
    if args.csv:
        names = list(deg)
        out.write(",".join(names) + "\n")
        data = np.column_stack([deg[n] for n in names])
        np.savetxt(out, data, delimiter=",", fmt="%.10g")
        return
    summary = {
        "parameters": params.model_dump(),
        "rate_hz": ref.rate_hz,
        "n_samples": len(ref),
        "dwell_s": ref.dwell_s,
        "knots_s": list(ref.knots_s),
        "theta_ref_min_deg": float(np.min(deg["theta_ref_deg"])),
        "theta_ref_max_deg": float(np.max(deg["theta_ref_deg"])),
        "omega_ref_max_dps": float(np.max(np.abs(deg["omega_ref_dps"]))),
        "alpha_max_deg": float(np.max(np.abs(deg["alpha_deg"]))),
        "band_width_deg": float(np.rad2deg(ref.band_width_rad)),
    }
    out.write(json.dumps(summary, allow_nan=False) + "\n")


def _cmd_protocol(args: argparse.Namespace, out: TextIO) -> None:
    if args.validate:
        try:
            with open(args.validate, encoding="utf-8") as fh:
                text = fh.read()
        except OSError as exc:
            raise CliError(f"cannot read {args.validate}: {exc.strerror or exc}") from None
        spec = validate_protocol(text)
    elif args.name:
        spec = get_template(args.name)
    else:
        out.write(json.dumps(sorted(TEMPLATES)) + "\n")
        return
    if args.plan:
        steps = [s.model_dump(mode="json") for s in expand_protocol(spec)]
        out.write(json.dumps(steps) + "\n")
    else:
        out.write(spec.model_dump_json() + "\n")


def _adjustment_tables(path: str) -> list[tuple[str, str]]:
    """(source name, CSV text) of every adjustments.csv in a ZIP, a folder, or the file itself."""
    target = Path(path)
    try:
        if target.is_dir():
            files = sorted(target.rglob("adjustments.csv"))
            return [(str(f), f.read_text(encoding="utf-8")) for f in files]
        if zipfile.is_zipfile(target):
            with zipfile.ZipFile(target) as archive:
                names = sorted(
                    n for n in archive.namelist() if n.rsplit("/", 1)[-1] == "adjustments.csv"
                )
                return [(f"{target}:{n}", archive.read(n).decode("utf-8")) for n in names]
        return [(str(target), target.read_text(encoding="utf-8"))]
    except OSError as exc:
        raise CliError(f"cannot read {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise CliError(f"{path}: not UTF-8 text") from None


def _jsonable(value: object) -> object:
    return (
        value if isinstance(value, (int, float, str, bool, dict)) or value is None else str(value)
    )


def _cmd_adapt(args: argparse.Namespace, out: TextIO) -> int:
    tables = _adjustment_tables(args.path)
    if not tables:
        raise CliError(f"{args.path}: no adjustments.csv found")
    checks: list[tuple[str, RowCheck]] = []
    for source, text in tables:
        try:
            rows = loads_rows(text)
        except ValueError as exc:
            raise CliError(f"{source}: {exc}") from None
        for row in rows:
            try:
                checks.append((source, check_row(row)))
            except ValueError as exc:
                raise CliError(f"{source}: {exc}") from None
    bad = [c for _, c in checks if not c.matches]
    if args.json:
        report = {
            "tables": [source for source, _ in tables],
            "checked": len(checks),
            "matched": len(checks) - len(bad),
            "mismatched": len(bad),
            "tasks": [
                {
                    "source": source,
                    "task_id": c.task_id,
                    "matches": c.matches,
                    "mismatches": {
                        k: {"stored": _jsonable(a), "recomputed": _jsonable(b)}
                        for k, (a, b) in c.mismatches.items()
                    },
                }
                for source, c in checks
            ],
        }
        out.write(json.dumps(report, allow_nan=False) + "\n")
    else:
        for source, c in checks:
            if c.matches:
                out.write(f"{c.task_id}  matches  ({source})\n")
                continue
            out.write(f"{c.task_id}  MISMATCH  ({source})\n")
            for key, (a, b) in c.mismatches.items():
                out.write(f"    {key}: stored {a!r}, re-computed {b!r}\n")
        out.write(f"{len(checks) - len(bad)} of {len(checks)} adjustment(s) re-compute\n")
    return 1 if bad else 0


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python -m training", description="Duet science core tools.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    m = sub.add_parser("metrics", help="per-task metrics of a sample CSV, as one JSON object")
    m.add_argument("file", help="CSV with t_s, theta_ref_deg, omega_ref_dps, theta_1_deg, ...")
    m.add_argument("--band-width", type=float, default=None, help="band width d in degrees")
    m.add_argument(
        "--measured-side",
        type=int,
        choices=(1, 2),
        default=2,
        help="terminal scored (default 2: the slave side by default convention)",
    )

    r = sub.add_parser("reference", help="generate a task reference (JSON summary or CSV)")
    r.add_argument("--speed", type=float, default=8.0, help="ramp speed, deg/s")
    r.add_argument("--peaks", default="60,75,50", help="comma-separated peak angles, deg")
    r.add_argument("--duration", type=float, default=70.0, help="task duration, s")
    r.add_argument("--band-width", type=float, default=4.0, help="band width d, deg")
    r.add_argument("--base-angle", type=float, default=0.0, help="base angle, deg")
    r.add_argument("--lead-in", type=float, default=2.0, help="lead-in at base, s")
    r.add_argument("--min-dwell", type=float, default=1.0, help="shortest dwell, s")
    r.add_argument("--corner-blend", type=float, default=0.0, help="corner blend, s")
    r.add_argument("--rate", type=float, default=1000.0, help="sample rate, Hz")
    r.add_argument("--rom", default=None, help="range of motion MIN,MAX in deg to check peaks")
    r.add_argument("--csv", action="store_true", help="print samples as CSV instead of JSON")

    pr = sub.add_parser("protocol", help="print a built-in protocol or validate a custom one")
    pr.add_argument("name", nargs="?", default=None, help="template name (omit to list)")
    pr.add_argument("--plan", action="store_true", help="print the expanded step plan")
    pr.add_argument("--validate", metavar="FILE", default=None, help="validate a protocol JSON")

    a = sub.add_parser(
        "adapt", help="re-compute the adaptation steps of an export and compare (exit 1: differ)"
    )
    a.add_argument("path", help="a session or subject export ZIP, its unpacked folder, or a CSV")
    a.add_argument("--json", action="store_true", help="print one JSON report")
    return p


def main(argv: Sequence[str] | None = None, out: TextIO | None = None) -> int:
    """Run the CLI; returns the exit status (0 ok, 1 an adaptation step differs, 2 bad input)."""
    stream = sys.stdout if out is None else out
    try:
        args = _parser().parse_args(argv)
    except SystemExit as exc:  # usage errors (already printed, one line) and --help
        return exc.code if isinstance(exc.code, int) else 2
    try:
        if args.command == "adapt":
            return _cmd_adapt(args, stream)
        if args.command == "metrics":
            _cmd_metrics(args, stream)
        elif args.command == "reference":
            _cmd_reference(args, stream)
        else:
            _cmd_protocol(args, stream)
    except (CliError, ValueError) as exc:
        sys.stderr.write(f"error: {_one_line(exc)}\n")
        return 2
    except BrokenPipeError:
        # the reader (e.g. `| head`) closed the pipe: not an error of ours;
        # point stdout at /dev/null so the interpreter's final flush is quiet
        if out is None:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        return 0
    return 0
