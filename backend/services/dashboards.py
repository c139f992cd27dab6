"""Subject progress, session report and cohort comparison (SPEC §7, issue 8). Never commits.

Definitions (our choices where SPEC leaves them open):

- The session scalar of a metric is the mean over the session's *completed
  'task' attempts* with that metric (``scored_mean`` in the sessions repository);
  practice runs and aborted attempts are excluded. Every retry counts. That is
  the session score's definition (docs/metrics.md, "Session score"): one
  predicate, ``TaskAttempt.scored`` (``SCORED_ATTEMPT`` in the sessions
  repository), and one mean, ``scored_mean``, for every view.
- The metrics are the catalogue's dashboard metrics (``training.catalogue``).
- Sessions are numbered 1, 2, … over the subject's sessions that have at least
  one completed task attempt, the same with or without filters; the fit
  ([KIM] §V, ``first_order_fit``) uses those numbers as x, so a filter that
  keeps sessions 2, 5, 9 still fits against 2, 5, 9.
- Phase effect ([LI] Table VI, ``phase_change``): the first task of a phase is
  its lowest task_index (earliest completed attempt), the last its highest
  (latest completed attempt); a phase with one task index has no effect.
- Cohorts: each subject's value is its relative improvement I on the chosen
  metric (``basis=improvement``, default — the [KIM] §VI comparison of
  improvements) or its last-session scalar (``basis=last``); the groups are
  compared by the exact tie-aware rank-sum test; first vs last session across
  subjects of each group by the paired t test and the signed-rank test; and
  (θ̄, θ_SD, ω_SD) by Hotelling's T², paired (first vs last) per group and
  two-sample between the groups' changes (last − first).
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Callable, Sequence
from datetime import timedelta
from typing import Any, TypeVar

import numpy as np
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.db.models import Subject, TaskAttempt, User
from backend.db.repositories.dashboards import DashboardRepository
from backend.db.repositories.sessions import SessionRepository, TaskRepository
from backend.errors import FieldValidationError
from backend.schemas.dashboards import (
    CohortComparison,
    CohortGroupOut,
    CohortSubjectRow,
    DistributionSummary,
    HotellingOut,
    MetricInfo,
    PairedOut,
    PhaseEffect,
    PhaseEffectSummary,
    ProgressFilters,
    ProgressSession,
    ProgressTask,
    RankSumOut,
    ReportPhase,
    ReportSummary,
    SessionReport,
    SubjectProgress,
    TimelineItem,
    Trend,
)
from backend.services.csv_cells import csv_text
from backend.services.sessions import get_session
from backend.services.subjects import get_subject
from backend.services.views import session_out, task_out
from training import catalogue, stats

__all__ = [
    "cohort_comparison",
    "cohort_csv",
    "metric_infos",
    "session_report",
    "subject_progress",
]

PHASE_KEYS = stats.PHASE_CHANGE_KEYS
DEFINITION = (
    "Each session's value is the mean over its completed tasks, every retry counted; "
    "practice runs and stopped tasks are left out."
)
T = TypeVar("T")


def _finite(value: Any) -> float | None:
    if value is None:
        return None
    f = float(value)
    return f if math.isfinite(f) else None


def _try(fn: Callable[..., T], *args: Any, **kwargs: Any) -> tuple[T | None, str | None]:
    """Run a training.stats call; its ValueError becomes the explanatory note."""
    try:
        return fn(*args, **kwargs), None
    except ValueError as exc:
        return None, str(exc)


def metric_infos() -> list[MetricInfo]:
    """The dashboards' metrics as the pages label them, from the catalogue."""
    return [MetricInfo.of(m) for m in catalogue.dashboard_metrics()]


def _values(row: Any) -> dict[str, float | None]:
    return {m: _finite(getattr(row, m)) for m in catalogue.dashboard_keys()}


def _progress_task(row: Any, session_number: int) -> ProgressTask:
    return ProgressTask(
        task_id=row.id,
        session_id=row.session_id,
        session_number=session_number,
        phase_index=row.phase_index,
        task_index=row.task_index,
        attempt=row.attempt,
        started_at=row.started_at,
        mode=row.mode,
        direction=row.direction,
        pattern=row.pattern,
        passed=row.passed,
        values=_values(row),
    )


def _trend(metric: str, xs: Sequence[float], ys: Sequence[float]) -> Trend:
    empty: dict[str, Any] = dict(
        slope=None,
        intercept=None,
        first_session=None,
        last_session=None,
        fitted_first=None,
        fitted_last=None,
        relative_improvement_pct=None,
    )
    if len(ys) < 2:
        return Trend(
            metric=metric,
            n_sessions=len(ys),
            note="a trend needs at least two sessions with this metric",
            **empty,
        )
    fit, note = _try(stats.first_order_fit, ys, xs)
    if fit is None:
        return Trend(metric=metric, n_sessions=len(ys), note=note, **empty)
    rel, rel_note = _try(stats.relative_improvement, ys, xs)
    first, last = min(xs), max(xs)
    return Trend(
        metric=metric,
        n_sessions=len(ys),
        slope=_finite(fit.slope),
        intercept=_finite(fit.intercept),
        first_session=int(first),
        last_session=int(last),
        fitted_first=_finite(fit.predict(first)),
        fitted_last=_finite(fit.predict(last)),
        relative_improvement_pct=_finite(rel),
        note=rel_note,
    )


def _phase_effects(tasks: Sequence[ProgressTask]) -> list[PhaseEffect]:
    by_phase: dict[tuple[str, int], list[ProgressTask]] = defaultdict(list)
    for t in tasks:
        by_phase[(t.session_id, t.phase_index)].append(t)
    out = []
    for (_sid, _p), items in by_phase.items():
        lo = min(t.task_index for t in items)
        hi = max(t.task_index for t in items)
        if lo == hi:
            continue
        firsts = [t for t in items if t.task_index == lo and _has_phase_keys(t)]
        lasts = [t for t in items if t.task_index == hi and _has_phase_keys(t)]
        if not firsts or not lasts:
            continue
        first = min(firsts, key=lambda t: (t.started_at, t.attempt))
        last = max(lasts, key=lambda t: (t.started_at, t.attempt))
        fv = {k: first.values[k] for k in PHASE_KEYS}
        lv = {k: last.values[k] for k in PHASE_KEYS}
        change = stats.phase_change(fv, lv)
        out.append(
            PhaseEffect(
                session_id=first.session_id,
                session_number=first.session_number,
                phase_index=first.phase_index,
                mode=first.mode,
                direction=first.direction,
                pattern=first.pattern,
                first_task_id=first.task_id,
                last_task_id=last.task_id,
                first=fv,
                last=lv,
                change=dict(change),
            )
        )
    return out


def _has_phase_keys(t: ProgressTask) -> bool:
    return all(t.values.get(k) is not None for k in PHASE_KEYS)


def _phase_summary(effects: Sequence[PhaseEffect]) -> list[PhaseEffectSummary]:
    groups: dict[tuple[str, str, str], list[PhaseEffect]] = defaultdict(list)
    for e in effects:
        groups[(e.mode, e.direction, e.pattern)].append(e)
    out = []
    for (mode, direction, pattern), items in sorted(groups.items()):
        s = stats.phase_change_summary([e.first for e in items], [e.last for e in items])
        out.append(
            PhaseEffectSummary(
                mode=mode,
                direction=direction,
                pattern=pattern,
                n=s.n,
                first_mean=dict(s.first_mean),
                last_mean=dict(s.last_mean),
                change_mean=dict(s.change_mean),
            )
        )
    return out


def _matches(row: Any, filters: ProgressFilters) -> bool:
    return (
        (filters.mode is None or row.mode == filters.mode)
        and (filters.direction is None or row.direction == filters.direction)
        and (filters.pattern is None or row.pattern == filters.pattern)
    )


def subject_progress(
    session: Session, subject_id: int, filters: ProgressFilters
) -> SubjectProgress:
    subject = get_subject(session, subject_id)
    repo = DashboardRepository(session)
    attempts = repo.scored_attempts_of(subject_id)
    trained = {a.session_id for a in attempts}
    numbers: dict[str, int] = {}
    session_rows = [s for s in repo.sessions_of(subject_id) if s.id in trained]
    for i, s in enumerate(session_rows, start=1):
        numbers[s.id] = i
    available = {
        "mode": sorted({a.mode for a in attempts}),
        "direction": sorted({a.direction for a in attempts}),
        "pattern": sorted({a.pattern for a in attempts}),
    }
    tasks = [_progress_task(a, numbers[a.session_id]) for a in attempts if _matches(a, filters)]
    keys = catalogue.dashboard_keys()
    means = {
        row[1]: (int(row[2]), dict(zip(keys, row[3:], strict=True)))
        for row in repo.session_means(
            [subject_id],
            keys,
            mode=filters.mode,
            direction=filters.direction,
            pattern=filters.pattern,
        )
    }
    sessions = []
    for s in session_rows:
        n, values = means.get(s.id, (0, {}))
        sessions.append(
            ProgressSession(
                session_id=s.id,
                session_number=numbers[s.id],
                created_at=s.created_at,
                started_at=s.started_at,
                status=s.status,
                protocol_name=s.protocol_name,
                n_tasks=n,
                values={m: _finite(values.get(m)) for m in keys},
            )
        )
    trends = []
    for m in keys:
        pts = [(s.session_number, v) for s in sessions if (v := s.values[m]) is not None]
        trends.append(_trend(m, [float(x) for x, _ in pts], [float(y) for _, y in pts]))
    effects = _phase_effects(tasks)
    note = None
    if not attempts:
        note = "This subject has no completed task attempts yet."
    elif not tasks:
        note = "No completed task attempts match the filters."
    return SubjectProgress(
        subject_id=subject.id,
        subject_code=subject.code,
        filters=filters,
        available=available,
        metrics=metric_infos(),
        sessions=[s for s in sessions if s.n_tasks > 0],
        tasks=tasks,
        trends=trends,
        phase_effects=effects,
        phase_summary=_phase_summary(effects),
        definition=DEFINITION,
        note=note,
    )


# --------------------------------------------------------------------------- session report


def _timeline(tasks: Sequence[TaskAttempt]) -> list[TimelineItem]:
    if not tasks:
        return []
    t0 = min(t.started_at for t in tasks)
    items: list[TimelineItem] = []
    for t in tasks:
        base = dict(
            task_id=t.id, phase_index=t.phase_index, task_index=t.task_index, attempt=t.attempt
        )
        name = f"{'Practice' if t.kind == 'practice' else 'Task'} {t.task_index + 1}"
        if t.attempt > 1:
            name += f" (attempt {t.attempt})"

        def at(offset: float, t: TaskAttempt = t) -> dict[str, Any]:
            when = t.started_at + timedelta(seconds=offset)
            return {"at": when, "t_session_s": (when - t0).total_seconds()}

        items.append(TimelineItem(**base, **at(0.0), kind="start", label=f"{name} started"))
        for event in t.events or []:
            offset = _finite(event.get("t_s")) or 0.0
            detail = event.get("detail")
            items.append(
                TimelineItem(
                    **base,
                    **at(offset),
                    kind="event",
                    label=f"{name}: {event.get('kind', 'event')}",
                    detail=detail if isinstance(detail, dict) else {},
                )
            )
        end_label = f"{name} ended" + (f" — score {t.score:.1f}" if t.score is not None else "")
        if t.status == "aborted" or t.fault_reason:
            items.append(
                TimelineItem(
                    **base,
                    **at(t.duration_s),
                    kind="fault",
                    label=f"{name} {t.status}: {t.fault_reason or 'no reason given'}",
                    detail={"status": t.status, "fault_reason": t.fault_reason},
                )
            )
        else:
            items.append(TimelineItem(**base, **at(t.duration_s), kind="end", label=end_label))
    items.sort(key=lambda i: (i.at, {"start": 0, "event": 1, "fault": 2, "end": 3}[i.kind]))
    return items


def _therapist(session: Session, user_id: int | None) -> str | None:
    """The name the printed report gives the session's therapist (who scheduled it)."""
    user = None if user_id is None else session.get(User, user_id)
    return None if user is None else (user.full_name or user.email)


def session_report(session: Session, session_id: str) -> SessionReport:
    training_session = get_session(session, session_id)
    subject = get_subject(session, training_session.subject_id)
    tasks = TaskRepository(session).for_session(session_id)
    phases = SessionRepository(session).phases(session_id)
    outs = [task_out(t) for t in tasks]
    progress_tasks = [
        _progress_task(a, 1) for a in DashboardRepository(session).scored_attempts_in(session_id)
    ]
    effects = {e.phase_index: e for e in _phase_effects(progress_tasks)}
    report_phases = []
    for p in phases:
        attempts = [o for o in outs if o.phase_index == p.phase_index]
        effect = effects.get(p.phase_index)
        report_phases.append(
            ReportPhase(
                phase_index=p.phase_index,
                name=p.name,
                mode=p.mode,
                direction=p.direction,
                pattern=p.pattern,
                task_count=p.task_count,
                attempts=attempts,
                effect=effect,
                effect_note=None
                if effect
                else "needs completed first and last tasks of the phase with θ̄, θ_SD, ω_SD",
            )
        )
    task_attempts = [t for t in tasks if t.kind == "task"]
    base = session_out(training_session, SessionRepository(session).score(session_id))
    return SessionReport(
        session=base,
        subject_code=subject.code,
        therapist=_therapist(session, training_session.created_by_id),
        protocol=training_session.protocol_spec,
        phases=report_phases,
        summary=ReportSummary(
            n_attempts=len(tasks),
            n_practice=sum(1 for t in tasks if t.kind == "practice"),
            n_task_attempts=len(task_attempts),
            n_passed=sum(1 for t in task_attempts if t.passed is True),
            n_failed=sum(1 for t in task_attempts if t.passed is False),
            n_aborted=sum(1 for t in tasks if t.status == "aborted"),
            mean_score=base.mean_score,
            duration_s=sum(t.duration_s for t in tasks),
        ),
        timeline=_timeline(tasks),
    )


# --------------------------------------------------------------------------- cohorts


def _summary(values: Sequence[float]) -> DistributionSummary:
    if not values:
        return DistributionSummary(
            n=0, mean=None, sd=None, median=None, q1=None, q3=None, min=None, max=None
        )
    a = np.asarray(values, dtype=np.float64)
    q1, med, q3 = (float(v) for v in np.percentile(a, [25, 50, 75]))
    return DistributionSummary(
        n=len(a),
        mean=_finite(a.mean()),
        sd=_finite(a.std(ddof=1)) if len(a) > 1 else None,
        median=_finite(med),
        q1=_finite(q1),
        q3=_finite(q3),
        min=_finite(a.min()),
        max=_finite(a.max()),
    )


def _significant(p: float | None) -> bool | None:
    return None if p is None else p < stats.ALPHA


def subjects_by_codes(session: Session, codes: Sequence[str]) -> tuple[list[Subject], list[str]]:
    """The subjects with these codes (exact, else the one case-insensitive match), in the
    order given, and the codes that match no subject (or more than one, ignoring case)."""
    wanted = list(dict.fromkeys(c.strip() for c in codes if c.strip()))
    if not wanted:
        return [], []
    rows = list(
        session.scalars(
            select(Subject).where(func.lower(Subject.code).in_([c.lower() for c in wanted]))
        )
    )
    exact = {s.code: s for s in rows}
    folded: dict[str, list[Subject]] = defaultdict(list)
    for s in rows:
        folded[s.code.lower()].append(s)
    found: list[Subject] = []
    unknown: list[str] = []
    for code in wanted:
        match = exact.get(code)
        if match is None and len(folded.get(code.lower(), [])) == 1:
            match = folded[code.lower()][0]
        if match is None:
            unknown.append(code)
        elif match not in found:
            found.append(match)
    return found, unknown


def resolve_group(
    session: Session,
    name: str,
    label: str | None,
    ids: Sequence[int] | None,
    codes: Sequence[str] | None = None,
) -> tuple[str, list[Subject]]:
    repo = DashboardRepository(session)
    if codes:
        found_c, unknown = subjects_by_codes(session, codes)
        field = f"{name.lower()}_codes"
        if unknown:
            listed = ", ".join(unknown)
            plural = "s" if len(unknown) > 1 else ""
            raise FieldValidationError(
                f"Group {name}: unknown subject code{plural} {listed}",
                fields={field: f"Unknown subject code{plural} {listed}"},
            )
        if not found_c:
            raise FieldValidationError(
                f"Group {name}: enter at least one subject code",
                fields={field: "Enter at least one subject code"},
            )
        return (label or ", ".join(s.code for s in found_c)), found_c
    field = f"{name.lower()}_ids" if ids else f"{name.lower()}_group"
    if ids:
        unique = list(dict.fromkeys(ids))
        found = repo.subjects_by_ids(unique)
        missing = sorted(set(unique) - {s.id for s in found})
        if missing:
            raise FieldValidationError(
                f"Group {name}: unknown subject id(s) {', '.join(map(str, missing))}",
                fields={field: f"unknown subject id(s): {', '.join(map(str, missing))}"},
            )
        return (label or f"{len(found)} chosen subject(s)"), found
    if label:
        return label, repo.subjects_by_group(label)
    raise FieldValidationError(
        f"Choose group {name}: a group label or a list of subject codes",
        fields={f"{name.lower()}_group": "Choose a group label or enter subject codes"},
    )


def cohort_comparison(
    session: Session,
    *,
    a_label: str | None,
    a_ids: Sequence[int] | None,
    b_label: str | None,
    b_ids: Sequence[int] | None,
    metric: str,
    basis: str,
    filters: ProgressFilters,
    a_codes: Sequence[str] | None = None,
    b_codes: Sequence[str] | None = None,
) -> CohortComparison:
    label_a, subjects_a = resolve_group(session, "A", a_label, a_ids, a_codes)
    label_b, subjects_b = resolve_group(session, "B", b_label, b_ids, b_codes)
    overlap = {s.id for s in subjects_a} & {s.id for s in subjects_b}
    if overlap:
        shared = ", ".join(sorted(s.code for s in subjects_a if s.id in overlap))
        field = "b_codes" if b_codes else "b_ids" if b_ids else "b_group"
        raise FieldValidationError(
            f"The two groups share subject(s): {shared}",
            fields={field: f"A subject may be in only one group ({shared} is in both)"},
        )
    everyone = [*subjects_a, *subjects_b]
    metrics = sorted({metric, *PHASE_KEYS}, key=catalogue.dashboard_keys().index)
    # (count of matching attempts, {metric: session mean}) per session, in session order
    rows_by_subject: dict[int, list[tuple[int, dict[str, float | None]]]] = defaultdict(list)
    if everyone:
        for row in DashboardRepository(session).session_means(
            [s.id for s in everyone],
            metrics,
            mode=filters.mode,
            direction=filters.direction,
            pattern=filters.pattern,
        ):
            rows_by_subject[row[0]].append(
                (int(row[2] or 0), dict(zip(metrics, row[3:], strict=True)))
            )

    subject_rows: list[CohortSubjectRow] = []
    # per group: (first, last) of the metric, and first/last vectors of PHASE_KEYS
    firsts: dict[str, list[float]] = {"A": [], "B": []}
    lasts: dict[str, list[float]] = {"A": [], "B": []}
    mv_first: dict[str, list[list[float]]] = {"A": [], "B": []}
    mv_last: dict[str, list[list[float]]] = {"A": [], "B": []}
    for name, group in (("A", subjects_a), ("B", subjects_b)):
        for subj in group:
            numbered = list(enumerate(rows_by_subject.get(subj.id, []), start=1))
            pts = [
                (float(n), float(v[metric]))  # type: ignore[arg-type]
                for n, (count, v) in numbered
                if count and v[metric] is not None
            ]
            note = None
            first = last = slope = rel = None
            if pts:
                first, last = pts[0][1], pts[-1][1]
            if len(pts) >= 2:
                firsts[name].append(pts[0][1])
                lasts[name].append(pts[-1][1])
                xs, ys = [p[0] for p in pts], [p[1] for p in pts]
                fit, note = _try(stats.first_order_fit, ys, xs)
                slope = fit.slope if fit else None
                rel, note = _try(stats.relative_improvement, ys, xs)
            else:
                note = (
                    "no sessions with this metric"
                    if not pts
                    else "only one session: no first-vs-last or improvement"
                )
            mv = [
                [float(v[k]) for k in PHASE_KEYS]  # type: ignore[arg-type]
                for _n, (count, v) in numbered
                if count and all(v[k] is not None for k in PHASE_KEYS)
            ]
            if len(mv) >= 2:
                mv_first[name].append(mv[0])
                mv_last[name].append(mv[-1])
            value = _finite(rel) if basis == "improvement" else _finite(last)
            subject_rows.append(
                CohortSubjectRow(
                    group=name,
                    subject_id=subj.id,
                    code=subj.code,
                    group_label=subj.group_label,
                    n_sessions=len(pts),
                    first=_finite(first),
                    last=_finite(last),
                    change=_finite(last - first)
                    if first is not None and last is not None
                    else None,
                    slope=_finite(slope),
                    improvement_pct=_finite(rel),
                    value=value,
                    note=note,
                )
            )

    values = {
        n: [r.value for r in subject_rows if r.group == n and r.value is not None]
        for n in ("A", "B")
    }
    notes: list[str] = []
    for name, group in (("A", subjects_a), ("B", subjects_b)):
        if not group:
            notes.append(f"Group {name} has no subjects.")
        elif len(values[name]) < len(group):
            notes.append(
                f"Group {name}: {len(group) - len(values[name])} of {len(group)} subject(s) "
                "have no value (too few sessions) and are left out."
            )
    groups = [
        CohortGroupOut(
            name=n,
            label=lab,
            subject_ids=[s.id for s in subs],
            values=[float(v) for v in values[n]],
            summary=_summary(values[n]),
        )
        for n, lab, subs in (("A", label_a, subjects_a), ("B", label_b, subjects_b))
    ]

    # rank-sum between groups
    na, nb = len(values["A"]), len(values["B"])
    if na < 2 or nb < 2:
        rank_sum = RankSumOut(
            statistic=None,
            pvalue=None,
            exact=None,
            n_a=na,
            n_b=nb,
            significant=None,
            note=f"groups need at least 2 subjects with a value each (A has {na}, B has {nb})",
        )
    else:
        res, note = _try(stats.rank_sum_test, values["A"], values["B"])
        rank_sum = RankSumOut(
            statistic=_finite(res.statistic) if res else None,
            pvalue=_finite(res.pvalue) if res else None,
            exact=res.exact if res else None,
            n_a=na,
            n_b=nb,
            z=_finite(res.z) if res else None,
            significant=_significant(res.pvalue) if res else None,
            note=note
            if note
            else (
                "all values are identical: no evidence of a difference"
                if len(set(values["A"] + values["B"])) == 1
                else None
            ),
        )

    paired: list[PairedOut] = []
    for n in ("A", "B"):
        for method in ("t", "signed-rank"):
            f, la = firsts[n], lasts[n]
            if len(f) < 2:
                paired.append(
                    PairedOut(
                        group=n,
                        method=method,
                        n=len(f),
                        statistic=None,
                        pvalue=None,
                        mean_difference=None,
                        significant=None,
                        note="needs at least 2 subjects with two or more sessions",
                    )
                )
                continue
            res_p, note = _try(stats.paired_test, f, la, method=method)
            paired.append(
                PairedOut(
                    group=n,
                    method=method,
                    n=len(f),
                    statistic=_finite(res_p.statistic) if res_p else None,
                    pvalue=_finite(res_p.pvalue) if res_p else None,
                    mean_difference=_finite(float(np.mean(np.subtract(la, f)))),
                    df=_finite(res_p.df) if res_p and res_p.df is not None else None,
                    significant=_significant(res_p.pvalue) if res_p else None,
                    note=note,
                )
            )

    hotelling: list[HotellingOut] = []
    p = len(PHASE_KEYS)

    def hot(
        test: str, group: str, n: int, fn: Callable[..., stats.HotellingResult], *args: Any
    ) -> None:
        res_h, note = _try(fn, *args)
        hotelling.append(
            HotellingOut(
                test=test,
                group=group,
                n=n,
                t2=_finite(res_h.statistic) if res_h else None,
                f=_finite(res_h.f) if res_h else None,
                df1=res_h.df1 if res_h else None,
                df2=res_h.df2 if res_h else None,
                pvalue=_finite(res_h.pvalue) if res_h else None,
                mean_difference=dict(
                    zip(PHASE_KEYS, (_finite(v) for v in res_h.mean_difference), strict=True)
                )
                if res_h
                else {k: None for k in PHASE_KEYS},
                significant=_significant(res_h.pvalue) if res_h else None,
                note=note,
            )
        )

    for n in ("A", "B"):
        k = len(mv_first[n])
        if k <= p:
            hotelling.append(
                HotellingOut(
                    test="paired",
                    group=n,
                    n=k,
                    t2=None,
                    f=None,
                    df1=None,
                    df2=None,
                    pvalue=None,
                    mean_difference={kk: None for kk in PHASE_KEYS},
                    significant=None,
                    note=f"needs more subjects than variables: {k} subject(s) with two or more "
                    f"sessions, {p} variables (θ̄, θ_SD, ω_SD)",
                )
            )
        else:
            hot("paired", n, k, stats.hotelling_t2_paired, mv_first[n], mv_last[n])
    ch: dict[str, Any] = {
        n: np.subtract(mv_last[n], mv_first[n]) if mv_first[n] else [] for n in ("A", "B")
    }
    n1, n2 = len(mv_first["A"]), len(mv_first["B"])
    if n1 < 2 or n2 < 2 or n1 + n2 <= p + 1:
        hotelling.append(
            HotellingOut(
                test="two-sample",
                group="A vs B",
                n=n1 + n2,
                t2=None,
                f=None,
                df1=None,
                df2=None,
                pvalue=None,
                mean_difference={k: None for k in PHASE_KEYS},
                significant=None,
                note=f"needs at least 2 subjects per group and more than {p + 1} in all "
                f"(A has {n1}, B has {n2})",
            )
        )
    else:
        hot("two-sample", "A vs B", n1 + n2, stats.hotelling_t2_two_sample, ch["A"], ch["B"])

    return CohortComparison(
        metric=metric,
        basis=basis,
        basis_description=(
            "each subject's relative improvement: how much their trend line changed from "
            "the first to the last session, as a percentage of the first"
            if basis == "improvement"
            else "each subject's value in their last session"
        ),
        filters=filters,
        alpha=stats.ALPHA,
        groups=groups,
        subjects=subject_rows,
        rank_sum=rank_sum,
        paired=paired,
        hotelling=hotelling,
        notes=notes,
    )


def cohort_csv(result: CohortComparison) -> str:
    """The per-subject table, one row per subject (group, code, sessions, values); text cells
    through backend/services/csv_cells.py (a group label like ``=1+1`` is written ``'=1+1``),
    numbers as numbers (a negative change stays ``-1.5``)."""
    header = [
        "group",
        "group_label",
        "subject_id",
        "code",
        "metric",
        "n_sessions",
        "first",
        "last",
        "change",
        "slope_per_session",
        "improvement_pct",
        "basis",
        "value",
        "note",
    ]
    rows = (
        [
            r.group,
            r.group_label,
            r.subject_id,
            r.code,
            result.metric,
            r.n_sessions,
            r.first,
            r.last,
            r.change,
            r.slope,
            r.improvement_pct,
            result.basis,
            r.value,
            r.note,
        ]
        for r in result.subjects
    )
    return csv_text(header, rows)
