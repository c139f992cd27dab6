"""Clinical assessments: record, list, pre/post comparison, ROM history. Never commits.

Pre/post ([KIM] Table III): by default the earliest and the latest assessment
by date; for each quantity measured in both, difference = post − pre in its
own points, percent = difference / pre × 100 (null with a note when pre is 0,
and for Modified Ashworth, an ordinal scale, where a percentage means nothing).
Modified Ashworth grades are coded 0, 1, 1.5 (for 1+), 2, 3, 4.

Fugl-Meyer (issue 16 item 4): items are entered one by one (training/assessments.py);
every subtotal and the motor total A–D are computed here from them, never typed:
``fma_total`` is stored as the sum of the scored motor items, and a typed total that
disagrees with the items is refused. Partial entry is allowed and reported as partial
(``missing`` items per section). The comparison has a row per section (A, B, C, D,
H, J motion, J pain) and the total, each with the items missing before and after.

Editing keeps the previous version: the row as it was goes to ``assessment_versions``
(as the API returned it), the row is updated and its ``version`` counts up, and the
audit trail records the edit with the fields it changed.

ROM history is derived from the current versions that carry a ROM; the subject
record keeps the current ROM that sets the rig's limits, and an assessment can copy
its ROM there (``apply_rom=true``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from datetime import date
from typing import Any, Literal

from sqlalchemy.orm import Session

from backend.db.base import utcnow
from backend.db.models import Assessment, AssessmentVersion, User
from backend.db.repositories.audit import record_audit
from backend.db.repositories.dashboards import AssessmentRepository
from backend.errors import FieldValidationError, NotFound
from backend.schemas.assessments import (
    ASHWORTH_NUMERIC,
    AssessmentComparison,
    AssessmentCreate,
    AssessmentList,
    AssessmentOut,
    AssessmentVersionList,
    AssessmentVersionOut,
    ComparisonRow,
    RomHistoryEntry,
)
from backend.schemas.subjects import SubjectUpdate, check_rom_order
from backend.services.subjects import get_subject, update_subject
from contracts.defaults import ROM_CHECK_MIN_SPAN_DEG
from training.assessments import FMA_SECTIONS, fma_scores
from training.envelope import Envelope

__all__ = [
    "assessments_json",
    "compare",
    "create_assessment",
    "delete_assessment",
    "get_assessment",
    "list_assessments",
    "list_versions",
    "update_assessment",
]

_ROM = ("rom_left_min_deg", "rom_left_max_deg", "rom_right_min_deg", "rom_right_max_deg")


def _checked_values(
    body: AssessmentCreate, *, apply_rom: bool, today: date | None
) -> tuple[dict[str, Any], dict[str, float | None]]:
    """The columns to store from a valid body (Fugl-Meyer total computed); 422 otherwise."""
    fields: dict[str, str] = {}
    if today is not None and body.assessed_on > today:
        fields["assessed_on"] = f"cannot be in the future (today is {today.isoformat()})"
    values = body.model_dump()
    rom = {k: values[k] for k in _ROM}
    fields.update(check_rom_order(rom))
    for side in ("left", "right"):
        pair = (rom[f"rom_{side}_min_deg"], rom[f"rom_{side}_max_deg"])
        if (pair[0] is None) != (pair[1] is None):
            fields[f"rom_{side}_max_deg"] = f"give both the minimum and the maximum for the {side}"
    items = {k: v for k, v in (values["fma_items"] or {}).items() if v is not None}
    values["fma_items"] = items or None
    motor = fma_scores(items)[1]
    if motor is not None:
        if body.fma_total is not None and body.fma_total != motor.points:
            fields["fma_total"] = (
                f"the items A–D add up to {motor.points} points; leave fma_total out, "
                "it is computed from the items"
            )
        values["fma_total"] = motor.points
    has_rom = any(v is not None for v in rom.values())
    if body.rom_method is not None and not has_rom:
        fields["rom_method"] = "a method is recorded with a range of motion only"
    if body.rom_method in ("passive", "active"):
        # Measured on the rig: a span under the minimum is a handle that was not moved.
        for side in ("left", "right"):
            low, high = rom[f"rom_{side}_min_deg"], rom[f"rom_{side}_max_deg"]
            if low is not None and high is not None and high - low < ROM_CHECK_MIN_SPAN_DEG:
                fields.setdefault(
                    f"rom_{side}_max_deg",
                    f"the {side} range is {high - low:g}°, less than the "
                    f"{ROM_CHECK_MIN_SPAN_DEG:g}° a range of motion on the rig needs",
                )
    if (
        values["fma_total"] is None
        and not items
        and not body.ashworth
        and not body.measures
        and not has_rom
    ):
        fields["body"] = "record at least one of fma_items, fma_total, ashworth, measures or a ROM"
    seen: set[tuple[str, str | None]] = set()
    for i, score in enumerate(body.ashworth):
        key = (score.muscle_group.lower(), score.side)
        if key in seen:
            fields[f"ashworth.{i}.muscle_group"] = "this muscle group (and side) is listed twice"
        seen.add(key)
    if apply_rom and not has_rom:
        fields["apply_rom"] = "this assessment has no range of motion to apply"
    if fields:
        raise FieldValidationError(
            "The assessment is not valid: " + "; ".join(f"{k}: {v}" for k, v in fields.items()),
            fields=fields,
        )
    return values, rom


def _apply_rom(
    session: Session,
    subject_id: int,
    rom: dict[str, float | None],
    actor_id: int,
    rig_limits: Envelope | None,
) -> None:
    changes = {k: v for k, v in rom.items() if v is not None}
    # Applied as the subject's ROM, it must fit the rig (422 otherwise).
    update_subject(session, subject_id, SubjectUpdate(**changes), actor_id, rig_limits=rig_limits)


def create_assessment(
    session: Session,
    subject_id: int,
    body: AssessmentCreate,
    actor_id: int,
    *,
    apply_rom: bool,
    today: date | None = None,
    rig_limits: Envelope | None = None,
) -> Assessment:
    subject = get_subject(session, subject_id)
    values, rom = _checked_values(body, apply_rom=apply_rom, today=today)
    assessment = Assessment(subject_id=subject.id, created_by_id=actor_id, version=1, **values)
    AssessmentRepository(session).add(assessment)
    record_audit(
        session,
        user_id=actor_id,
        action="assessment.create",
        entity="assessment",
        entity_id=assessment.id,
        detail={"subject_id": subject.id, "apply_rom": apply_rom},
    )
    if apply_rom:
        _apply_rom(session, subject.id, rom, actor_id, rig_limits)
    return assessment


def get_assessment(session: Session, subject_id: int, assessment_id: int) -> Assessment:
    found = AssessmentRepository(session).get(assessment_id)
    if found is None or found.subject_id != subject_id:
        raise NotFound(f"Assessment {assessment_id} not found for subject {subject_id}")
    return found


def update_assessment(
    session: Session,
    subject_id: int,
    assessment_id: int,
    body: AssessmentCreate,
    actor_id: int,
    *,
    apply_rom: bool,
    today: date | None = None,
    rig_limits: Envelope | None = None,
) -> Assessment:
    """Replace an assessment's content, keeping the version it replaces (and auditing)."""
    get_subject(session, subject_id)
    found = get_assessment(session, subject_id, assessment_id)
    values, rom = _checked_values(body, apply_rom=apply_rom, today=today)
    before = AssessmentOut.model_validate(found).model_dump(mode="json")
    changed = sorted(k for k, v in values.items() if getattr(found, k) != v)
    repo = AssessmentRepository(session)
    repo.add_version(
        AssessmentVersion(
            assessment_id=found.id,
            version=found.version,
            content=before,
            superseded_by_id=actor_id,
            superseded_at=utcnow(),
        )
    )
    for key, value in values.items():
        setattr(found, key, value)
    found.version += 1
    found.updated_by_id = actor_id
    found.updated_at = utcnow()
    session.flush()
    record_audit(
        session,
        user_id=actor_id,
        action="assessment.update",
        entity="assessment",
        entity_id=found.id,
        detail={
            "subject_id": subject_id,
            "version": found.version,
            "previous_version": found.version - 1,
            "changed": changed,
            "apply_rom": apply_rom,
        },
    )
    if apply_rom:
        _apply_rom(session, subject_id, rom, actor_id, rig_limits)
    return found


def list_versions(session: Session, subject_id: int, assessment_id: int) -> AssessmentVersionList:
    found = get_assessment(session, subject_id, assessment_id)
    rows = AssessmentRepository(session).versions(found.id)
    emails = {
        u.id: u.email
        for u in session.query(User).filter(User.id.in_({r.superseded_by_id for r in rows}))
    }
    return AssessmentVersionList(
        assessment_id=found.id,
        current_version=found.version,
        versions=[
            AssessmentVersionOut(
                version=r.version,
                superseded_at=r.superseded_at,
                superseded_by=emails.get(r.superseded_by_id) if r.superseded_by_id else None,
                content=AssessmentOut.model_validate(r.content),
            )
            for r in rows
        ],
    )


def delete_assessment(session: Session, subject_id: int, assessment_id: int, actor_id: int) -> None:
    repo = AssessmentRepository(session)
    found = get_assessment(session, subject_id, assessment_id)
    record_audit(
        session,
        user_id=actor_id,
        action="assessment.delete",
        entity="assessment",
        entity_id=assessment_id,
        detail={
            **AssessmentOut.model_validate(found).model_dump(mode="json"),
            "earlier_versions": [v.content for v in repo.versions(found.id)],
        },
    )
    repo.delete(found)  # with its earlier versions


@dataclass(frozen=True)
class _Quantity:
    group: Literal["fugl_meyer", "ashworth", "measure", "rom"]
    label: str
    unit: str
    value: int | float
    max_points: int | None = None
    missing: int | None = None


_FMA_LABELS = {s.key: s.label for s in FMA_SECTIONS}


def _quantities(a: Assessment) -> dict[str, _Quantity]:
    """key → quantity for everything comparable in one assessment (A–D first, as on the form)."""
    out: dict[str, _Quantity] = {}
    sections, motor = fma_scores(a.fma_items or {})
    if a.fma_total is not None:
        out["fma_total"] = _Quantity(
            "fugl_meyer",
            "Fugl-Meyer UE motor total (A–D)",
            "points",
            int(a.fma_total),
            66,
            motor.missing if motor else 0,
        )
    for sec in sections:
        out[f"fma:{sec.key}"] = _Quantity(
            "fugl_meyer", _FMA_LABELS[sec.key], "points", sec.points, sec.max_points, sec.missing
        )
    for score in a.ashworth:
        group, side = str(score["muscle_group"]), score.get("side")
        label = f"Modified Ashworth — {group}" + (f" ({side})" if side else "")
        key = f"ashworth:{group.lower()}:{side or ''}"
        out[key] = _Quantity(
            "ashworth", label, "grade (1+ = 1.5)", ASHWORTH_NUMERIC[str(score["grade"])]
        )
    for m in a.measures:
        name, unit = str(m["name"]), str(m.get("unit") or "")
        out[f"measure:{name.lower()}:{unit}"] = _Quantity("measure", name, unit, float(m["value"]))  # type: ignore[arg-type]
    for side in ("left", "right"):
        low, high = getattr(a, f"rom_{side}_min_deg"), getattr(a, f"rom_{side}_max_deg")
        if low is not None and high is not None:
            out[f"rom:{side}"] = _Quantity(
                "rom", f"Range of motion, {side}", "°", float(high - low)
            )
    return out


def _order(key: str) -> int:
    # Fugl-Meyer rows in form order (total, A, B, C, D, H, J), the rest as recorded.
    if key == "fma_total":
        return 0
    if key.startswith("fma:"):
        return 1 + [s.key for s in FMA_SECTIONS].index(key[4:])
    return 100


def compare(pre: Assessment | None, post: Assessment | None) -> AssessmentComparison:
    if pre is None or post is None or pre.id == post.id:
        return AssessmentComparison(
            pre_id=pre.id if pre else None,
            post_id=post.id if post else None,
            pre_date=pre.assessed_on if pre else None,
            post_date=post.assessed_on if post else None,
            rows=[],
            note="A pre/post comparison needs two assessments.",
        )
    before, after = _quantities(pre), _quantities(post)
    keys = [*before, *(k for k in after if k not in before)]
    rows = []
    for key in sorted(keys, key=_order):  # stable: the rest keep their order
        q = before.get(key) or after[key]
        b = before[key].value if key in before else None
        a = after[key].value if key in after else None
        b_missing = before[key].missing if key in before else None
        a_missing = after[key].missing if key in after else None
        diff = None if a is None or b is None else a - b
        pct: float | None = None
        notes = []
        if diff is None:
            notes.append("measured only " + ("before" if a is None else "after"))
        elif q.group == "ashworth":
            notes.append("ordinal scale: no percentage")
        elif b == 0:
            notes.append("pre value is 0: percentage undefined")
        else:
            assert b is not None
            pct = diff / abs(b) * 100.0
        partial = [
            f"{n} item{'s' if n != 1 else ''} not scored {when}"
            for n, when in ((b_missing, "before"), (a_missing, "after"))
            if n
        ]
        if partial:
            notes.append("partial: " + ", ".join(partial))
        rows.append(
            ComparisonRow(
                key=key,
                group=q.group,
                label=q.label,
                unit=q.unit,
                pre=b,
                post=a,
                difference=diff,
                percent=pct,
                note="; ".join(notes) or None,
                max_points=q.max_points,
                pre_missing=b_missing,
                post_missing=a_missing,
            )
        )
    return AssessmentComparison(
        pre_id=pre.id,
        post_id=post.id,
        pre_date=pre.assessed_on,
        post_date=post.assessed_on,
        rows=rows,
    )


def list_assessments(
    session: Session, subject_id: int, pre_id: int | None = None, post_id: int | None = None
) -> AssessmentList:
    subject = get_subject(session, subject_id)
    items = AssessmentRepository(session).for_subject(subject_id)
    by_id = {a.id: a for a in items}
    for name, given in (("pre_id", pre_id), ("post_id", post_id)):
        if given is not None and given not in by_id:
            raise FieldValidationError(
                f"Assessment {given} is not one of this subject's",
                fields={name: "not an assessment of this subject"},
            )
    pre = by_id[pre_id] if pre_id is not None else (items[0] if items else None)
    post = by_id[post_id] if post_id is not None else (items[-1] if items else None)
    history = []
    for a in items:
        if all(getattr(a, k) is None for k in _ROM):
            continue
        spans = {}
        for side in ("left", "right"):
            low, high = getattr(a, f"rom_{side}_min_deg"), getattr(a, f"rom_{side}_max_deg")
            spans[side] = None if low is None or high is None else high - low
        history.append(
            RomHistoryEntry(
                assessment_id=a.id,
                assessed_on=a.assessed_on,
                assessor=a.assessor,
                rom_method=a.rom_method,
                left_span_deg=spans["left"],
                right_span_deg=spans["right"],
                **{k: getattr(a, k) for k in _ROM},
            )
        )
    return AssessmentList(
        subject_id=subject_id,
        items=[AssessmentOut.model_validate(a) for a in items],
        comparison=compare(pre, post),
        rom_history=history,
        current_rom={k: getattr(subject, k) for k in _ROM},
    )


def assessments_json(session: Session, subject_id: int) -> bytes:
    """The subject's assessments, comparison and ROM history as JSON for the subject ZIP."""
    payload: dict[str, Any] = list_assessments(session, subject_id).model_dump(mode="json")
    return json.dumps(payload, indent=2).encode()
