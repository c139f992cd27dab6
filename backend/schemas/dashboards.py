"""Subject progress, session report and cohort comparison (issue 8).

JSON has no NaN: every statistic that cannot be computed is null, with a note
saying why.
"""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, Field, WithJsonSchema

from backend.schemas.sessions import SessionOut, TaskOut
from training import catalogue

__all__ = [
    "CohortComparison",
    "CohortGroupOut",
    "CohortGroups",
    "CohortSubjectRow",
    "DistributionSummary",
    "HotellingOut",
    "MetricInfo",
    "MetricKey",
    "PairedOut",
    "PhaseEffect",
    "PhaseEffectSummary",
    "ProgressFilters",
    "ProgressSession",
    "ProgressTask",
    "RankSumOut",
    "ReportPhase",
    "ReportSummary",
    "SessionReport",
    "SubjectProgress",
    "TimelineItem",
    "Trend",
]


def _dashboard_metric(value: str) -> str:
    keys = catalogue.dashboard_keys()
    if value not in keys:
        raise ValueError(f"unknown metric {value!r}: one of {', '.join(keys)}")
    return value


#: A metric of the dashboards (``training.catalogue.dashboard_keys()``); the OpenAPI enum and
#: the check both come from the catalogue.
MetricKey = Annotated[
    str,
    AfterValidator(_dashboard_metric),
    WithJsonSchema({"type": "string", "enum": list(catalogue.dashboard_keys())}),
]
Values = dict[str, float | None]


class MetricInfo(BaseModel):
    """A dashboard metric as the pages label it (from ``training.catalogue``)."""

    key: MetricKey
    label: str = Field(description="Words first, the paper's symbol second")
    unit: str = Field(description="Unit as shown beside a value ('°', '°/s'); '' for none")
    better: Literal["higher", "lower"]
    decimals: int = Field(description="Decimals the pages show")

    @classmethod
    def of(cls, spec: catalogue.MetricSpec) -> MetricInfo:
        return cls(
            key=spec.key,
            label=spec.title,
            unit=spec.display_unit,
            better=spec.better,
            decimals=spec.decimals,
        )


class ProgressFilters(BaseModel):
    mode: str | None = None
    direction: str | None = None
    pattern: str | None = None


class ProgressTask(BaseModel):
    task_id: str
    session_id: str
    session_number: int
    phase_index: int
    task_index: int
    attempt: int
    started_at: datetime
    mode: str
    direction: str
    pattern: str
    passed: bool | None
    values: Values


class ProgressSession(BaseModel):
    session_id: str
    session_number: int = Field(
        description="1, 2, … over the subject's sessions that have a completed task attempt"
    )
    created_at: datetime
    started_at: datetime | None
    status: str
    protocol_name: str
    n_tasks: int = Field(description="Completed 'task' attempts matching the filters")
    values: Values = Field(description="Session scalar per metric: mean over those attempts")


class Trend(BaseModel):
    """First-order fit across sessions and relative improvement I ([KIM] Eq. 15)."""

    metric: MetricKey
    n_sessions: int
    slope: float | None
    intercept: float | None
    first_session: int | None
    last_session: int | None
    fitted_first: float | None
    fitted_last: float | None
    relative_improvement_pct: float | None = Field(
        description="I = (X̂(S) − X̂(1))/X̂(1)·100 on the fit"
    )
    note: str | None = None


class PhaseEffect(BaseModel):
    """First vs last task of one phase ([LI] Table VI); change = last − first."""

    session_id: str
    session_number: int
    phase_index: int
    mode: str
    direction: str
    pattern: str
    first_task_id: str
    last_task_id: str
    first: Values
    last: Values
    change: Values


class PhaseEffectSummary(BaseModel):
    mode: str
    direction: str
    pattern: str
    n: int
    first_mean: Values
    last_mean: Values
    change_mean: Values


class SubjectProgress(BaseModel):
    subject_id: int
    subject_code: str
    filters: ProgressFilters
    available: dict[str, list[str]] = Field(description="Filter values present in the data")
    metrics: list[MetricInfo]
    sessions: list[ProgressSession]
    tasks: list[ProgressTask]
    trends: list[Trend]
    phase_effects: list[PhaseEffect]
    phase_summary: list[PhaseEffectSummary]
    definition: str = Field(
        description="How the session scalar is formed (practice and aborted runs excluded)"
    )
    note: str | None = None


class ReportSummary(BaseModel):
    n_attempts: int
    n_practice: int
    n_task_attempts: int
    n_passed: int
    n_failed: int
    n_aborted: int
    mean_score: float | None
    duration_s: float


class ReportPhase(BaseModel):
    phase_index: int
    name: str
    mode: str
    direction: str
    pattern: str
    task_count: int
    attempts: list[TaskOut]
    effect: PhaseEffect | None
    effect_note: str | None = None


class TimelineItem(BaseModel):
    at: datetime
    t_session_s: float = Field(description="Seconds since the session's first attempt started")
    task_id: str
    phase_index: int
    task_index: int
    attempt: int
    kind: Literal["start", "end", "event", "fault"]
    label: str
    detail: dict[str, Any] = Field(default_factory=dict)


class SessionReport(BaseModel):
    session: SessionOut
    subject_code: str
    therapist: str | None = Field(
        default=None, description="Who scheduled the session: full name, else email"
    )
    protocol: dict[str, Any]
    phases: list[ReportPhase]
    summary: ReportSummary
    timeline: list[TimelineItem]


class DistributionSummary(BaseModel):
    n: int
    mean: float | None
    sd: float | None
    median: float | None
    q1: float | None
    q3: float | None
    min: float | None
    max: float | None


class CohortGroupOut(BaseModel):
    name: Literal["A", "B"]
    label: str
    subject_ids: list[int]
    values: list[float] = Field(description="One value per subject that has one (the basis)")
    summary: DistributionSummary


class CohortSubjectRow(BaseModel):
    group: Literal["A", "B"]
    subject_id: int
    code: str
    group_label: str | None
    n_sessions: int
    first: float | None = Field(description="First session scalar")
    last: float | None = Field(description="Last session scalar")
    change: float | None = Field(description="last − first")
    slope: float | None = Field(description="Slope of the first-order fit per session")
    improvement_pct: float | None = Field(description="Relative improvement I ([KIM] Eq. 15)")
    value: float | None = Field(description="The value compared between the groups")
    note: str | None = None


class RankSumOut(BaseModel):
    statistic: float | None = Field(description="W: sum of group A's midranks")
    pvalue: float | None
    exact: bool | None
    n_a: int
    n_b: int
    z: float | None = None
    significant: bool | None
    note: str | None = None


class PairedOut(BaseModel):
    group: Literal["A", "B"]
    method: Literal["t", "signed-rank"]
    n: int
    statistic: float | None
    pvalue: float | None
    mean_difference: float | None = Field(description="mean(last − first)")
    df: float | None = None
    significant: bool | None
    note: str | None = None


class HotellingOut(BaseModel):
    test: Literal["paired", "two-sample"]
    group: Literal["A", "B", "A vs B"]
    n: int
    t2: float | None
    f: float | None
    df1: int | None
    df2: int | None
    pvalue: float | None
    mean_difference: Values
    significant: bool | None
    note: str | None = None


class CohortComparison(BaseModel):
    metric: MetricKey
    basis: Literal["improvement", "last"]
    basis_description: str
    filters: ProgressFilters
    alpha: float
    groups: list[CohortGroupOut]
    subjects: list[CohortSubjectRow]
    rank_sum: RankSumOut
    paired: list[PairedOut]
    hotelling: list[HotellingOut]
    notes: list[str]


class CohortGroups(BaseModel):
    groups: list[dict[str, Any]] = Field(description='[{"label": "robot", "n_subjects": 12}, …]')
