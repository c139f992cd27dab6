"""training.envelope: the effective envelope is an intersection and never widens."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from training.envelope import (
    Envelope,
    EnvelopeError,
    effective_envelope,
    intersect,
    intersect_deg,
    protocol_violations,
)
from training.protocol import get_template
from training.schemas import ProtocolSpec

RIG = Envelope.symmetric_deg(-30.0, 150.0)


@st.composite
def envelopes(draw: st.DrawFn) -> Envelope:
    """Any valid layer in degrees, including ones far wider than the rig."""
    values = []
    for _ in (1, 2):
        lo = draw(st.floats(-180.0, 179.0))
        values += [lo, draw(st.floats(lo + 0.01, 180.0))]
    return Envelope(*(math.radians(v) for v in values))


@given(
    layers=st.lists(
        st.none()
        | st.tuples(st.floats(-180, 179), st.floats(0.01, 200)).map(
            lambda r: {
                "theta_1_min_deg": r[0],
                "theta_1_max_deg": r[0] + r[1],
                "theta_2_min_deg": r[0],
                "theta_2_max_deg": r[0] + r[1],
            }
        ),
        min_size=1,
        max_size=4,
    )
)
@settings(max_examples=300, deadline=None)
def test_intersect_deg_answers_with_given_values_never_wider(
    layers: list[dict[str, float] | None],
) -> None:
    named = [(f"l{i}", d) for i, d in enumerate(layers)]
    if all(d is None for d in layers):
        with pytest.raises(EnvelopeError):
            intersect_deg(named)
        return
    try:
        out = intersect_deg(named)
    except EnvelopeError:
        return
    for d in layers:
        if d is not None:
            assert out["theta_1_min_deg"] >= d["theta_1_min_deg"]
            assert out["theta_1_max_deg"] <= d["theta_1_max_deg"]
    for key, value in out.items():
        assert any(d is not None and d[key] == value for d in layers)


@given(
    subject=st.none() | envelopes(),
    session=st.none() | envelopes(),
    firmware=st.none() | envelopes(),
)
@settings(max_examples=400, deadline=None)
def test_the_effective_envelope_is_never_wider_than_any_layer(
    subject: Envelope | None, session: Envelope | None, firmware: Envelope | None
) -> None:
    try:
        env = effective_envelope(RIG, firmware=firmware, subject=subject, session=session)
    except EnvelopeError as exc:
        # Empty: a clear error naming the terminal, never an inverted envelope.
        assert exc.field in ("theta_1", "theta_2")
        assert "share no range" in str(exc) and "°" in str(exc)
        return
    for layer in (RIG, firmware, subject, session):
        if layer is not None:
            assert env.within(layer)
    for k in (1, 2):
        lo, hi = env.bounds_rad(k)
        assert lo < hi


@given(a=envelopes(), b=envelopes())
@settings(max_examples=200, deadline=None)
def test_intersection_is_commutative_and_idempotent(a: Envelope, b: Envelope) -> None:
    try:
        ab = intersect([("a", a), ("b", b)])
    except EnvelopeError:
        with pytest.raises(EnvelopeError):
            intersect([("b", b), ("a", a)])
        return
    assert ab == intersect([("b", b), ("a", a)])
    assert intersect([("ab", ab), ("a", a)]) == ab


def test_a_wide_subject_range_cannot_widen_the_rig() -> None:
    wide = Envelope.symmetric_deg(-180.0, 180.0)
    env = effective_envelope(RIG, subject=wide, session=wide)
    assert env == RIG
    assert env.to_deg() == pytest.approx(
        {
            "theta_1_min_deg": -30.0,
            "theta_1_max_deg": 150.0,
            "theta_2_min_deg": -30.0,
            "theta_2_max_deg": 150.0,
        }
    )


def test_an_empty_intersection_is_an_error_naming_the_layers() -> None:
    with pytest.raises(EnvelopeError) as caught:
        effective_envelope(RIG, subject=Envelope.symmetric_deg(155.0, 170.0))
    text = str(caught.value)
    assert caught.value.field == "theta_1"
    assert "rig limits [-30, 150]°" in text and "subject range of motion [155, 170]°" in text


def test_layers_from_degrees_need_every_bound() -> None:
    with pytest.raises(EnvelopeError) as caught:
        Envelope.from_deg({"theta_1_min_deg": 0.0, "theta_1_max_deg": 90.0, "theta_2_min_deg": 0.0})
    assert caught.value.field == "theta_2_max_deg"
    with pytest.raises(EnvelopeError):
        Envelope.from_deg(
            {
                "theta_1_min_deg": 10.0,
                "theta_1_max_deg": 10.0,
                "theta_2_min_deg": 0.0,
                "theta_2_max_deg": 90.0,
            }
        )
    with pytest.raises(EnvelopeError):
        Envelope.from_deg(
            {
                "theta_1_min_deg": "x",
                "theta_1_max_deg": 10.0,
                "theta_2_min_deg": 0.0,
                "theta_2_max_deg": 90.0,
            }
        )
    with pytest.raises(EnvelopeError):
        Envelope(0.0, math.inf, 0.0, 1.0)


@given(base=envelopes(), margin=st.floats(0.0, 0.2), cap=envelopes())
@settings(max_examples=200, deadline=None)
def test_a_widened_backstop_never_exceeds_its_cap(
    base: Envelope, margin: float, cap: Envelope
) -> None:
    try:
        wide = base.widened(margin, cap=cap)
    except EnvelopeError:
        return
    assert wide.within(cap)


def _with_peak(spec: ProtocolSpec, peak_deg: float) -> ProtocolSpec:
    phase = spec.phases[0]
    task = phase.tasks[0].model_copy(update={"peaks_deg": [peak_deg]})
    return spec.model_copy(update={"phases": [phase.model_copy(update={"tasks": [task]})]})


def test_protocol_violations_name_the_field_and_the_degrees() -> None:
    spec = _with_peak(get_template("quick-demo"), 170.0)
    bad = protocol_violations(
        spec, effective_envelope(RIG, subject=Envelope.symmetric_deg(-180.0, 180.0))
    )
    assert bad == {"phases.0.tasks.0": "peaks_deg[0]=170° outside the envelope [-30, 150]°"}
    assert protocol_violations(_with_peak(spec, 60.0), RIG) == {}


@given(peak=st.floats(-179.0, 179.0), env=envelopes())
@settings(max_examples=200, deadline=None)
def test_a_protocol_passes_only_when_its_angles_fit_the_shared_range(
    peak: float, env: Envelope
) -> None:
    spec = _with_peak(get_template("quick-demo"), peak)
    bad = protocol_violations(spec, env)
    deg = env.to_deg()  # the check is in degrees, as entered (1e-9° resolution)
    lo = max(deg["theta_1_min_deg"], deg["theta_2_min_deg"])
    hi = min(deg["theta_1_max_deg"], deg["theta_2_max_deg"])
    task = spec.phases[0].tasks[0]
    fits = lo < hi and all(lo <= a <= hi for a in (task.base_angle_deg, *task.peaks_deg))
    assert (not bad) == fits
