"""Clinical assessments: record, list, pre/post comparison, ROM history. Never commits.

Pre/post ([KIM] Table III): by default the earliest and the latest assessment
by date; for each quantity measured in both, difference = post − pre in its
own points, percent = difference / pre × 100 (null with a note when pre is 0,
and for Modified Ashworth, an ordinal scale, where a percentage means nothing).
Modified Ashworth grades are coded 0, 1, 1.5 (for 1+), 2, 3, 4.

ROM history is derived from the assessments that carry a ROM (append-only,
since assessments are never edited); the subject record keeps the current ROM
that sets the rig's limits, and an assessment can copy its ROM there
(``apply_rom=true``).
"""

from __future__ import annotations

import json
from datetime import date
from typing import Any

from sqlalchemy.orm import Session

from backend.db.models import Assessment
from backend.db.repositories.audit import record_audit
from backend.db.repositories.dashboards import AssessmentRepository
from backend.errors import FieldValidationError, NotFound
from backend.schemas.assessments import (
    ASHWORTH_NUMERIC,
    AssessmentComparison,
    AssessmentCreate,
    AssessmentList,
    AssessmentOut,
    ComparisonRow,
    RomHistoryEntry,
)
from backend.schemas.subjects import SubjectUpdate, check_rom_order
from backend.services.subjects import get_subject, update_subject
from contracts.defaults import ROM_CHECK_MIN_SPAN_DEG
from training.envelope import Envelope

__all__ = [
    "assessments_json",
    "compare",
    "create_assessment",
    "delete_assessment",
    "list_assessments",
]

_ROM = ("rom_left_min_deg", "rom_left_max_deg", "rom_right_min_deg", "rom_right_max_deg")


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
    if body.fma_items is not None:
        total = sum(body.fma_items.values())
        if body.fma_total is None:
            values["fma_total"] = total
            if total > 66:
                fields["fma_items"] = f"item scores add up to {total}, above the maximum 66"
        elif total != body.fma_total:
            fields["fma_items"] = f"item scores add up to {total} but fma_total is {body.fma_total}"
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
    if values["fma_total"] is None and not body.ashworth and not body.measures and not has_rom:
        fields["body"] = "record at least one of fma_total, ashworth, measures or a ROM"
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
    assessment = Assessment(subject_id=subject.id, created_by_id=actor_id, **values)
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
        changes = {k: v for k, v in rom.items() if v is not None}
        # Applied as the subject's ROM, it must fit the rig (422 otherwise).
        update_subject(
            session, subject.id, SubjectUpdate(**changes), actor_id, rig_limits=rig_limits
        )
    return assessment


def delete_assessment(session: Session, subject_id: int, assessment_id: int, actor_id: int) -> None:
    repo = AssessmentRepository(session)
    found = repo.get(assessment_id)
    if found is None or found.subject_id != subject_id:
        raise NotFound(f"Assessment {assessment_id} not found for subject {subject_id}")
    record_audit(
        session,
        user_id=actor_id,
        action="assessment.delete",
        entity="assessment",
        entity_id=assessment_id,
        detail=AssessmentOut.model_validate(found).model_dump(mode="json"),
    )
    repo.delete(found)


def _quantities(a: Assessment) -> dict[str, tuple[str, str, float]]:
    """key → (label, unit, value) for everything comparable in one assessment."""
    out: dict[str, tuple[str, str, float]] = {}
    if a.fma_total is not None:
        out["fma_total"] = ("Fugl-Meyer UE total", "points (0–66)", float(a.fma_total))
    for score in a.ashworth:
        group, side = str(score["muscle_group"]), score.get("side")
        label = f"Modified Ashworth — {group}" + (f" ({side})" if side else "")
        key = f"ashworth:{group.lower()}:{side or ''}"
        out[key] = (label, "grade (1+ = 1.5)", ASHWORTH_NUMERIC[str(score["grade"])])
    for m in a.measures:
        name, unit = str(m["name"]), str(m.get("unit") or "")
        out[f"measure:{name.lower()}:{unit}"] = (name, unit, float(m["value"]))  # type: ignore[arg-type]
    for side in ("left", "right"):
        low, high = getattr(a, f"rom_{side}_min_deg"), getattr(a, f"rom_{side}_max_deg")
        if low is not None and high is not None:
            out[f"rom:{side}"] = (f"Range of motion, {side}", "°", float(high - low))
    return out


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
    rows = []
    for key in [*before, *(k for k in after if k not in before)]:
        label, unit, _ = before.get(key) or after[key]
        b = before[key][2] if key in before else None
        a = after[key][2] if key in after else None
        diff = None if a is None or b is None else a - b
        pct: float | None = None
        note = None
        if diff is None:
            note = "measured only " + ("before" if a is None else "after")
        elif key.startswith("ashworth:"):
            note = "ordinal scale: no percentage"
        elif b == 0:
            note = "pre value is 0: percentage undefined"
        else:
            assert b is not None
            pct = diff / abs(b) * 100.0
        rows.append(
            ComparisonRow(
                key=key,
                label=label,
                unit=unit,
                pre=b,
                post=a,
                difference=diff,
                percent=pct,
                note=note,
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
