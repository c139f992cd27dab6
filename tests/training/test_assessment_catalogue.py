"""The Fugl-Meyer UE and Modified Ashworth catalogues (training/assessments.py)."""

from __future__ import annotations

from training.assessments import (
    ASHWORTH_GRADES,
    FMA_ITEM_BY_KEY,
    FMA_ITEMS,
    FMA_MOTOR_MAX,
    FMA_MOTOR_SECTIONS,
    FMA_SECTIONS,
    fma_scores,
)


def test_the_standard_form_sections_and_maxima() -> None:
    assert [(s.key, s.max_points, len(s.items)) for s in FMA_SECTIONS] == [
        ("A", 36, 18),
        ("B", 10, 5),
        ("C", 14, 7),
        ("D", 6, 3),
        ("H", 12, 6),
        ("JM", 24, 12),
        ("JP", 24, 12),
    ]
    assert sum(len(s.items) for s in FMA_MOTOR_SECTIONS) == 33 and FMA_MOTOR_MAX == 66
    assert len(FMA_ITEM_BY_KEY) == len(FMA_ITEMS)  # keys are unique
    reflex = [i.key for i in FMA_ITEMS if i.scores == (0, 2)]
    assert reflex == ["a_reflex_flexors", "a_reflex_extensors"]
    names = {i.name for i in FMA_ITEMS}
    assert {"Hand to lumbar spine", "Circumduction", "c. Pincer grasp", "Dysmetria"} <= names


def test_scores_are_computed_and_partial_is_counted() -> None:
    sections, total = fma_scores({"a_reflex_flexors": 2, "b_circumduction": 1, "d_time": 0})
    assert [(s.key, s.points, s.missing) for s in sections] == [
        ("A", 2, 17),
        ("B", 1, 4),
        ("D", 0, 2),
    ]
    assert total is not None and (total.points, total.scored, total.missing) == (3, 3, 30)
    only_sensation, no_motor = fma_scores({"h_position_wrist": 2})
    assert [s.key for s in only_sensation] == ["H"] and no_motor is None
    full = {i.key: i.max_points for s in FMA_MOTOR_SECTIONS for i in s.items}
    _, complete = fma_scores(full)
    assert complete is not None and complete.complete and complete.points == 66


def test_ashworth_grades_in_order() -> None:
    assert ASHWORTH_GRADES == ("0", "1", "1+", "2", "3", "4")
