"""The clinical assessment catalogues, defined once (issue 16 item 4).

Fugl-Meyer Assessment of the upper extremity (FMA-UE; Fugl-Meyer et al. 1975, the
item list and scoring of the standard protocol form, Gothenburg revision): the motor
part A–D (33 items, 66 points) and the optional sections H (sensation, 12 points),
J (passive joint motion, 24 points) and J (joint pain, 24 points). And the Modified
Ashworth scale (Bohannon & Smith 1987) with a standard list of upper-limb muscle
groups.

The backend validates against these tuples, computes every subtotal and total from
the item scores, and ``make openapi`` writes them into the front end as
``frontend/src/assessmentCatalogue.gen.ts``: nothing here is copied by hand.

Pure: standard library only (import-linter contract ``training-pure``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

__all__ = [
    "ASHWORTH_GRADES",
    "ASHWORTH_MUSCLE_GROUPS",
    "ASHWORTH_NUMERIC",
    "ASHWORTH_SIDES",
    "FMA_ITEMS",
    "FMA_ITEM_BY_KEY",
    "FMA_MOTOR_MAX",
    "FMA_MOTOR_SECTIONS",
    "FMA_SECTIONS",
    "FmaItem",
    "FmaSection",
    "SectionScore",
    "fma_scores",
]


@dataclass(frozen=True)
class FmaItem:
    key: str
    section: str
    #: The heading the item sits under on the form ("Flexor synergy"); "" when none.
    group: str
    name: str
    #: The scores the protocol allows: 0, 1, 2; the reflex items of A.I only 0 or 2.
    scores: tuple[int, ...] = (0, 1, 2)

    @property
    def max_points(self) -> int:
        return max(self.scores)


@dataclass(frozen=True)
class FmaSection:
    key: str
    label: str
    #: Part of the motor total (0–66); H and the two J sections are optional and apart.
    motor: bool
    items: tuple[FmaItem, ...]

    @property
    def max_points(self) -> int:
        return sum(i.max_points for i in self.items)


def _section(key: str, label: str, motor: bool, rows: list[tuple[str, str, str]]) -> FmaSection:
    items = tuple(
        FmaItem(
            key=f"{key.lower()}_{slug}",
            section=key,
            group=group,
            name=name,
            scores=(0, 2) if group == "I. Reflex activity" else (0, 1, 2),
        )
        for slug, group, name in rows
    )
    return FmaSection(key=key, label=label, motor=motor, items=items)


_REFLEX = "I. Reflex activity"
_FLEX = "II. Volitional movement within synergies — flexor synergy"
_EXT = "II. Volitional movement within synergies — extensor synergy"
_MIX = "III. Volitional movement mixing synergies"
_OUT = "IV. Volitional movement with little or no synergy"
_NORMAL = "V. Normal reflex activity"
_JOINTS = [
    ("shoulder_flexion", "Shoulder", "Shoulder flexion (0°–180°)"),
    ("shoulder_abduction", "Shoulder", "Shoulder abduction (0°–90°)"),
    ("shoulder_external_rotation", "Shoulder", "Shoulder external rotation"),
    ("shoulder_internal_rotation", "Shoulder", "Shoulder internal rotation"),
    ("elbow_flexion", "Elbow", "Elbow flexion"),
    ("elbow_extension", "Elbow", "Elbow extension"),
    ("forearm_pronation", "Forearm", "Forearm pronation"),
    ("forearm_supination", "Forearm", "Forearm supination"),
    ("wrist_flexion", "Wrist", "Wrist flexion"),
    ("wrist_extension", "Wrist", "Wrist extension"),
    ("finger_flexion", "Fingers", "Finger flexion"),
    ("finger_extension", "Fingers", "Finger extension"),
]

FMA_SECTIONS: tuple[FmaSection, ...] = (
    _section(
        "A",
        "A. Upper extremity",
        True,
        [
            ("reflex_flexors", _REFLEX, "Flexors: biceps and finger flexors"),
            ("reflex_extensors", _REFLEX, "Extensors: triceps"),
            ("flexor_shoulder_retraction", _FLEX, "Shoulder retraction"),
            ("flexor_shoulder_elevation", _FLEX, "Shoulder elevation"),
            ("flexor_shoulder_abduction", _FLEX, "Shoulder abduction (90°)"),
            ("flexor_shoulder_external_rotation", _FLEX, "Shoulder external rotation"),
            ("flexor_elbow_flexion", _FLEX, "Elbow flexion"),
            ("flexor_forearm_supination", _FLEX, "Forearm supination"),
            ("extensor_shoulder_adduction", _EXT, "Shoulder adduction / internal rotation"),
            ("extensor_elbow_extension", _EXT, "Elbow extension"),
            ("extensor_forearm_pronation", _EXT, "Forearm pronation"),
            ("mixing_hand_to_lumbar_spine", _MIX, "Hand to lumbar spine"),
            ("mixing_shoulder_flexion_0_90", _MIX, "Shoulder flexion 0°–90°"),
            (
                "mixing_pronation_supination",
                _MIX,
                "Pronation / supination (elbow 90°, shoulder 0°)",
            ),
            ("out_shoulder_abduction_0_90", _OUT, "Shoulder abduction 0°–90°"),
            ("out_shoulder_flexion_90_180", _OUT, "Shoulder flexion 90°–180°"),
            (
                "out_pronation_supination",
                _OUT,
                "Pronation / supination (elbow 0°, shoulder 30°–90° flexion)",
            ),
            ("normal_reflex_activity", _NORMAL, "Biceps, triceps, finger flexors"),
        ],
    ),
    _section(
        "B",
        "B. Wrist",
        True,
        [
            ("stability_elbow_90", "", "Stability at 15° dorsiflexion, elbow at 90°"),
            ("repeated_elbow_90", "", "Repeated dorsiflexion / volar flexion, elbow at 90°"),
            ("stability_elbow_0", "", "Stability at 15° dorsiflexion, elbow at 0°"),
            ("repeated_elbow_0", "", "Repeated dorsiflexion / volar flexion, elbow at 0°"),
            ("circumduction", "", "Circumduction"),
        ],
    ),
    _section(
        "C",
        "C. Hand",
        True,
        [
            ("mass_flexion", "", "Mass flexion"),
            ("mass_extension", "", "Mass extension"),
            ("grasp_a_hook", "Grasp", "a. Hook grasp"),
            ("grasp_b_thumb_adduction", "Grasp", "b. Thumb adduction"),
            ("grasp_c_pincer", "Grasp", "c. Pincer grasp"),
            ("grasp_d_cylinder", "Grasp", "d. Cylinder grasp"),
            ("grasp_e_spherical", "Grasp", "e. Spherical grasp"),
        ],
    ),
    _section(
        "D",
        "D. Coordination / speed",
        True,
        [
            ("tremor", "Finger from knee to nose, 5 times", "Tremor"),
            ("dysmetria", "Finger from knee to nose, 5 times", "Dysmetria"),
            ("time", "Finger from knee to nose, 5 times", "Time"),
        ],
    ),
    _section(
        "H",
        "H. Sensation",
        False,
        [
            ("light_touch_upper_arm", "Light touch", "Upper arm"),
            ("light_touch_palm", "Light touch", "Palm of hand"),
            ("position_shoulder", "Position sense", "Shoulder"),
            ("position_elbow", "Position sense", "Elbow"),
            ("position_wrist", "Position sense", "Wrist"),
            ("position_thumb", "Position sense", "Thumb (interphalangeal joint)"),
        ],
    ),
    _section("JM", "J. Passive joint motion", False, [(s, g, n) for s, g, n in _JOINTS]),
    _section("JP", "J. Joint pain", False, [(s, g, n) for s, g, n in _JOINTS]),
)
FMA_MOTOR_SECTIONS: tuple[FmaSection, ...] = tuple(s for s in FMA_SECTIONS if s.motor)
FMA_ITEMS: tuple[FmaItem, ...] = tuple(i for s in FMA_SECTIONS for i in s.items)
FMA_ITEM_BY_KEY: dict[str, FmaItem] = {i.key: i for i in FMA_ITEMS}
FMA_MOTOR_MAX = sum(s.max_points for s in FMA_MOTOR_SECTIONS)


@dataclass(frozen=True)
class SectionScore:
    """A section's points from the items scored so far; ``missing`` items not scored."""

    key: str
    label: str
    points: int
    max_points: int
    scored: int
    missing: int

    @property
    def complete(self) -> bool:
        return self.missing == 0


def fma_scores(items: Mapping[str, int]) -> tuple[list[SectionScore], SectionScore | None]:
    """Per-section subtotals and the motor total (A–D) computed from the item scores.

    A section none of whose items is scored is left out (optional sections usually are);
    the motor total is None when no motor item is scored. Unknown keys are ignored here:
    the schema refuses them on input.
    """
    sections: list[SectionScore] = []
    for section in FMA_SECTIONS:
        scored = [items[i.key] for i in section.items if i.key in items]
        if not scored:
            continue
        sections.append(
            SectionScore(
                key=section.key,
                label=section.label,
                points=sum(scored),
                max_points=section.max_points,
                scored=len(scored),
                missing=len(section.items) - len(scored),
            )
        )
    motor = [s for s in sections if s.key in {m.key for m in FMA_MOTOR_SECTIONS}]
    if not motor:
        return sections, None
    motor_items = sum(len(s.items) for s in FMA_MOTOR_SECTIONS)
    motor_scored = sum(s.scored for s in motor)
    total = SectionScore(
        key="total",
        label="Fugl-Meyer UE motor total (A–D)",
        points=sum(s.points for s in motor),
        max_points=FMA_MOTOR_MAX,
        scored=motor_scored,
        missing=motor_items - motor_scored,
    )
    return sections, total


#: Modified Ashworth grades, in order (Bohannon & Smith 1987); strings, so "1+" round-trips.
ASHWORTH_GRADES: tuple[str, ...] = ("0", "1", "1+", "2", "3", "4")
#: The usual numeric coding for differences (1+ = 1.5); whole grades stay ints.
ASHWORTH_NUMERIC: dict[str, int | float] = {"0": 0, "1": 1, "1+": 1.5, "2": 2, "3": 3, "4": 4}
ASHWORTH_SIDES: tuple[str, ...] = ("left", "right")
#: The upper-limb muscle groups the form offers (free names stay possible through the API).
ASHWORTH_MUSCLE_GROUPS: tuple[str, ...] = (
    "shoulder adductors / internal rotators",
    "elbow flexors",
    "elbow extensors",
    "forearm pronators",
    "forearm supinators",
    "wrist flexors",
    "wrist extensors",
    "finger flexors",
    "finger extensors",
    "thumb flexors / adductors",
)

assert len([i for s in FMA_MOTOR_SECTIONS for i in s.items]) == 33
assert [s.max_points for s in FMA_SECTIONS] == [36, 10, 14, 6, 12, 24, 24]
