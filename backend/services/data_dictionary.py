"""The data dictionary, generated from the code so it cannot drift (docs/data-dictionary.md)."""

from __future__ import annotations

from contracts.recording import CHANNELS
from training import catalogue
from training.adjustment_table import ADJUSTMENT_COLUMNS

__all__ = ["SESSION_COLUMNS", "TASK_COLUMNS", "data_dictionary_markdown"]

#: Leading columns of a subject's metrics table (all tasks of all its sessions).
SESSION_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("session_number", "—", "the subject's session number, from 1 (oldest first)"),
    ("session_date", "UTC", "session start (its scheduling time if it never started), ISO 8601"),
)

#: Per-task descriptive columns in the metrics table.
TASK_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("session_id", "—", "training session UUID"),
    ("task_id", "—", "task attempt UUID (the upload's Idempotency-Key)"),
    ("phase_index", "—", "phase number in the protocol, from 0"),
    ("task_index", "—", "task number in the phase, from 0 (practice runs repeat task 0)"),
    ("attempt", "—", "attempt number of this task, from 1 (a score below 60 is repeated)"),
    ("kind", "—", "practice or task"),
    ("status", "—", "completed, or aborted (fault or stop; kept and marked)"),
    ("fault_reason", "—", "latched safety fault that aborted the task, if any"),
    ("mode", "—", "passive-driven, active-assisted or active-resisted (SPEC §4)"),
    ("direction", "—", "left-to-right or right-to-left: which limb provides the active force"),
    ("pattern", "—", "bimanual or unilateral"),
    ("measured_side", "—", "terminal scored as θ_s: 1 (left) or 2 (right)"),
    ("started_at", "UTC", "task start, ISO 8601"),
    ("duration_s", "s", "recorded duration"),
    ("sample_count", "—", "samples at 1 kHz"),
    ("speed_dps", "deg/s", "reference ramp speed v (SPEC §5)"),
    ("band_width_deg", "deg", "band width d (SPEC §5)"),
    (
        "peak_scale",
        "1",
        "amplitude scale s the task ran at, adaptive phases only (SPEC §8; empty otherwise): "
        "its peaks are base + s·(protocol peak − base), held inside the subject's range",
    ),
    ("peaks_deg", "deg", "peak angle per period, ';'-separated"),
    ("passed", "—", "score ≥ the phase's retry threshold (60 by default)"),
)


def data_dictionary_markdown() -> str:
    lines = [
        "# Duet data dictionary",
        "",
        "Generated from `contracts/recording.py`, `training/catalogue.py` (the metrics) and",
        "`backend/services/data_dictionary.py` (a test keeps this file equal to the",
        "generator's output). Every export ZIP contains this file.",
        "",
        "## Sample files (one per task: `samples.csv`, `.parquet`, `.mat`)",
        "",
        "1 kHz, one row per control tick. Exports use degrees; recordings at rest are",
        "SI (the `recording name` column) with the unit in each Parquet field's metadata.",
        "The first seven columns are the layout `python -m training metrics` reads.",
        "",
        "| export column | unit | recording name | meaning | source |",
        "|---|---|---|---|---|",
    ]
    for c in CHANNELS:
        unit = c.unit.replace("rad", "deg") if c.export_scale != 1.0 else c.unit
        lines.append(
            f"| {c.export_name or c.name} | {unit} | {c.name} | {c.description} | {c.source} |"
        )
    lines += [
        "",
        "## Metrics table (`metrics.csv`, `.parquet`, `.mat`, `.json`; one row per task attempt)",
        "",
        "The report's and the subject page's \"Metrics CSV / Parquet / .mat\" buttons download",
        "this table: `GET /api/v1/sessions/{id}/metrics.{csv,parquet,mat,json}` for one",
        "session, `GET /api/v1/subjects/{id}/metrics.{csv,parquet,mat}` for every task of every",
        "session of a subject (staff only). Units are in the column names (`_deg`, `_dps`,",
        "`_s`, `_pct`) and in the table below. A subject's table starts with two more columns:",
        "",
        "| column | unit | meaning |",
        "|---|---|---|",
    ]
    lines += [f"| {name} | {unit} | {meaning} |" for name, unit, meaning in SESSION_COLUMNS]
    lines += [
        "",
        "Then, in every metrics table:",
        "",
        "| column | unit | meaning |",
        "|---|---|---|",
    ]
    lines += [f"| {name} | {unit} | {meaning} |" for name, unit, meaning in TASK_COLUMNS]
    lines += ["", "| metric | unit | definition | source |", "|---|---|---|---|"]
    lines += [f"| {m.key} | {m.unit} | {m.definition} | {m.source} |" for m in catalogue.METRICS]
    lines += [
        "",
        "A metric is empty (CSV) or null (JSON) when it is undefined for the task — for",
        "example torque metrics without torque channels, or a task aborted before it had",
        "two samples (`metrics_error` then says why). No metric is ever NaN.",
        "",
        "Formats: CSV (UTF-8, header row; `passed` is True or False). Parquet: typed",
        "columns (integers, booleans, float64, text; `started_at` and `session_date` as",
        "ISO 8601 text) with each field's unit in its metadata (`unit`), a missing value",
        "null. MATLAB `.mat` (v5, compressed): one column vector per column — numbers as",
        "double, `passed` as 1/0, text as a cell array of char; a missing number is NaN there",
        "(MATLAB has no null), missing text an empty string — and `column_names` and",
        "`units` cell arrays in column order.",
        "",
        "## Text cells in CSV files (formula injection)",
        "",
        "Every CSV the backend writes (metrics tables, sample files, the ZIPs' CSVs, the",
        "cohort table) follows one rule (`backend/services/csv_cells.py`, after OWASP's",
        '"CSV Injection"): a text cell that starts with `=`, `+`, `-`, `@`, a tab or a',
        "carriage return is written with a single quote in front, so a spreadsheet shows it",
        "as text instead of running it as a formula — a fault reason `=HYPERLINK(…)` reads",
        "`'=HYPERLINK(…)`, a group label `-2+3` reads `'-2+3`, and a `peaks_deg` list that",
        "starts with a negative peak (text, not a number) reads `'-10;20`. The original",
        "text is the cell without that first quote. Numbers are never changed: a negative",
        "value is written as a number (`-1.5`). A cell holding a comma, a quote, a line",
        "feed or a carriage return is quoted, so it cannot spill into the next cell or row.",
        "Parquet, `.mat` and JSON hold the text unchanged.",
        "",
    ]
    lines += [
        "## Adaptation steps (`adjustments.csv`; one row per task that set the next one's)",
        "",
        'In adaptive phases (SPEC §8, docs/metrics.md "Adaptive difficulty") each task',
        "runs at a difficulty — band width d, speed v, peak scale s: the metrics table's",
        "`band_width_deg`, `speed_dps` and `peak_scale` — and its metrics give one step Δk",
        "([MIAO] Eq. 12–15) that sets the next task's. A session's ZIP (and each session",
        "folder of a subject's ZIP) holds every step with its inputs, weights and result;",
        "`python -m training adapt EXPORT.zip` re-computes each one and says whether it",
        "matches (exit status 1 when one does not; `--json` for a report).",
        "",
        "| column | unit | meaning |",
        "|---|---|---|",
    ]
    lines += [f"| {name} | {unit} | {meaning} |" for name, unit, meaning in ADJUSTMENT_COLUMNS]
    lines += [
        "",
        "## Subject ZIP extras",
        "",
        "- `subject.json`: the pseudonymous record (code, year of birth, sex, height_cm,",
        "  weight_kg, dominant hand, impaired side, diagnosis, group, ROM per side in degrees).",
        "- `assessments.json`: clinical assessments, current versions (Fugl-Meyer upper",
        "  extremity item by item in `fma_items`, keys as in docs/assessments.md; the",
        "  computed `fma_sections` A, B, C, D, H, JM, JP and `fma_motor` (A–D, 0–66) with",
        "  points, maximum and items not scored; `fma_total` the A–D points; Modified",
        "  Ashworth per muscle group and side as the grades 0, 1, 1+, 2, 3, 4, coded 0, 1,",
        "  1.5, 2, 3, 4 for differences; free-form measures with units; `version`), the",
        "  pre/post comparison per item group and total in points and percent ([KIM]",
        "  Table III) and the range-of-motion history.",
        "- `sessions/NNN-<id>/`: `session.json` (protocol, position limits in degrees,",
        "  `status`: scheduled, running, paused, completed, aborted or interrupted — the",
        "  rig's gateway went silent or restarted during it, with `interrupted_at` and",
        "  `status_reason`), `metrics.csv`, `adjustments.csv` (the adaptation steps, header",
        "  only when none ran) and `tasks/*.csv` (one sample file per attempt).",
        "",
    ]
    lines += [
        "## Recordings at rest and backups",
        "",
        "Each task's upload is kept as it arrived: one Parquet file (SI channels above,",
        "the task metadata as `duet.task` JSON in the schema). The bytes live in the",
        "recording store, named by their SHA-256 (`DUET_RECORDINGS_DIR/ab/abcd…`); the",
        "database's `recordings` table keeps what they are:",
        "",
        "| column | unit | meaning |",
        "|---|---|---|",
        "| task_id | — | the task attempt (also the upload's Idempotency-Key) |",
        "| media_type | — | `application/vnd.apache.parquet` |",
        "| size_bytes | bytes | length of the stored file |",
        "| sha256 | — | SHA-256 of the file, lowercase hex: its name in the store |",
        "",
        "A backup (`python -m backend backup DEST`) is a directory: `database.sqlite3`",
        "(SQLite) or `database.pgdump` (PostgreSQL, `pg_dump --format=custom`),",
        "`recordings/` (the referenced files, same layout) and `manifest.json`:",
        "",
        "| field | unit | meaning |",
        "|---|---|---|",
        "| format, version | — | `duet-backup`, 1 |",
        "| created_at | UTC | when the snapshot was taken, ISO 8601 |",
        "| app_version | — | Duet version that wrote it |",
        "| database.kind | — | `sqlite` or `postgresql` (restore needs the same kind) |",
        "| database.file, .sha256, .size_bytes | —, —, bytes | the database file and its hash |",
        "| database.alembic_revision | — | schema revision of the snapshot |",
        "| tables | rows | row count per table in the snapshot |",
        "| recordings[].sha256, .size_bytes | —, bytes | every recording the snapshot names |",
        "",
    ]
    return "\n".join(lines)
