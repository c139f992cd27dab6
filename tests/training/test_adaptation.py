"""Adaptive difficulty and subject-specific range (SPEC §8, [MIAO] §II.C–D)."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import assume, event, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from training import metrics as M
from training.adaptation import (
    DEFAULT_TASK_MARGIN_RAD,
    AdaptationConfig,
    AdjustmentRecord,
    BandErrorMetric,
    Difficulty,
    DifficultyBounds,
    IndicatorInputs,
    RangeOfMotion,
    RomSource,
    SubjectLimits,
    VelocityErrorMetric,
    adapt,
    apply_difficulty,
    compute_indicators,
    delta_k,
    delta_k_range,
    fit_task_to_range,
    indicator_inputs,
    normalised_indicator,
    step_difficulty,
    subject_limits,
    weighted_adjustment,
)
from training.reference import generate_reference
from training.schemas import TaskParameters

rad = math.radians

#: Inputs exactly at the default targets (θ̄* = 0.25°, ω_SD* = 3.6 °/s, S* = 80).
AT_TARGET = IndicatorInputs(band_error_rad=rad(0.25), velocity_error_rad_s=rad(3.6), score=80.0)


def inputs(band_deg: float = 0.25, vel_dps: float = 3.6, score: float = 80.0) -> IndicatorInputs:
    return IndicatorInputs(
        band_error_rad=rad(band_deg), velocity_error_rad_s=rad(vel_dps), score=score
    )


def field_locs(err: ValidationError) -> set[tuple[int | str, ...]]:
    return {tuple(e["loc"]) for e in err.errors()}


# ------------------------------------------------------------------ [MIAO]'s equations


# [MIAO] §III.A: Q_thr = 20 mm, Θ_thr = 10°, T_thr = 5 s; ω_q, ω_θ, ω_t = 0.04, −0.02, −0.04.
Q_THR, THETA_THR, T_THR = 0.020, 10.0, 5.0
MIAO_WEIGHTS = (0.04, -0.02, -0.04)


def test_miao_indicators_eq_12_to_14_by_hand() -> None:
    # e_q = 5 mm → 5/20 = 0.25 (Eq. 12); e_θ = 4° → 4/10 = 0.4 (Eq. 13)
    assert normalised_indicator(0.005, 0.0, Q_THR, floor=None) == pytest.approx(0.25)
    assert normalised_indicator(4.0, 0.0, THETA_THR, floor=None) == pytest.approx(0.4)
    # t_d = 150 mm at 15 mm/s = 10 s; t = 12 s → e_t = 2 s → 2/5 = 0.4 (Eq. 11, 14)
    t_d = 0.150 / 0.015
    assert normalised_indicator(12.0, t_d, T_THR, floor=None) == pytest.approx(0.4)
    # Eq. 4/9/11 saturate at the threshold: 30 mm → 1, t = 20 s (e_t = 10 s > 5 s) → 1
    assert normalised_indicator(0.030, 0.0, Q_THR, floor=None) == 1.0
    assert normalised_indicator(20.0, t_d, T_THR, floor=None) == 1.0
    # Eq. 11 caps only from above: t = 2 s (8 s early) gives −8/5 in the paper ...
    assert normalised_indicator(2.0, t_d, T_THR, floor=None) == pytest.approx(-1.6)
    # ... and our default floor holds it at −1.
    assert normalised_indicator(2.0, t_d, T_THR) == -1.0


def test_miao_eq_15_worked_example() -> None:
    # Δk = 0.04·0.25 + (−0.02)·0.4 + (−0.04)·0.4 = 0.010 − 0.008 − 0.016 = −0.014
    assert weighted_adjustment((0.25, 0.4, 0.4), MIAO_WEIGHTS) == pytest.approx(-0.014, abs=1e-15)
    # t saturated (e_t' = 1): 0.010 − 0.008 − 0.040 = −0.038
    assert weighted_adjustment((0.25, 0.4, 1.0), MIAO_WEIGHTS) == pytest.approx(-0.038, abs=1e-15)
    assert weighted_adjustment((0.0, 0.0, 0.0), MIAO_WEIGHTS) == 0.0


def test_equation_helpers_reject_bad_input() -> None:
    with pytest.raises(ValueError, match="3 indicators for 2 weights"):
        weighted_adjustment((0.1, 0.2, 0.3), (1.0, 1.0))
    with pytest.raises(ValueError, match="indicator 1"):
        weighted_adjustment((0.1, math.nan), (1.0, 1.0))
    with pytest.raises(ValueError, match="overflows"):
        weighted_adjustment((1e300, 1e300), (1e300, 1e300))
    with pytest.raises(ValueError, match="threshold must be positive"):
        normalised_indicator(1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="value must be finite"):
        normalised_indicator(math.inf, 0.0, 1.0)


# ------------------------------------------------------------------ our indicators


def test_worked_example_defaults_by_hand() -> None:
    """θ̄ = 0.5°, ω_SD = 5 °/s, score 70 with the default config and bounds."""
    rec = adapt(inputs(0.5, 5.0, 70.0), Difficulty())
    # e'_band  = min(0.5 − 0.25, 1)/1       = 0.25
    # e'_vel   = min(5 − 3.6, 3.6)/3.6      = 1.4/3.6 = 7/18
    # e'_score = min(80 − 70, 20)/20        = 0.5
    assert rec.indicators.band_error == pytest.approx(0.25, rel=1e-12)
    assert rec.indicators.velocity_error == pytest.approx(7 / 18, rel=1e-12)
    assert rec.indicators.score_deficit == pytest.approx(0.5, rel=1e-12)
    # Δk = 0.04·0.25 + 0.02·7/18 + 0.04·0.5 = 0.01 + 0.0077… + 0.02 = 17/450
    assert rec.contributions.band_error == pytest.approx(0.01, rel=1e-12)
    assert rec.contributions.velocity_error == pytest.approx(0.14 / 18, rel=1e-12)
    assert rec.contributions.score_deficit == pytest.approx(0.02, rel=1e-12)
    assert rec.delta_k == pytest.approx(17 / 450, rel=1e-12)
    assert rec.delta_k == pytest.approx(0.0377778, abs=1e-7)
    # e^(17/450) = 1.0385004…: d = 4·1.0385 = 4.1540°, v = 8/1.0385 = 7.7034 °/s, s = 0.96293
    assert rec.after.band_width_deg == pytest.approx(4.154002, abs=1e-6)
    assert rec.after.speed_dps == pytest.approx(7.703415, abs=1e-6)
    assert rec.after.peak_scale == pytest.approx(0.962927, abs=1e-6)
    assert rec.clipped_at == {} and not rec.clipped
    assert rec.direction == "easier"


def test_indicators_from_real_task_metrics() -> None:
    """A constant offset of 2d/3 (score exactly 60) with perfect velocity tracking."""
    ref = generate_reference(TaskParameters())
    d = ref.band_width_rad
    th = ref.theta_ref_rad + 2.0 * d / 3.0
    w = ref.omega_ref_rad_s
    m = M.compute_task_metrics(ref.t_s, ref.theta_ref_rad, w, th, th, w, w, d)
    assert m.score == 60.0
    ind = compute_indicators(m)
    # θ̄ = 2d/3 − d/2 = d/6 = 0.6667°: (0.6667 − 0.25)/1 = 0.41667
    assert ind.band_error == pytest.approx((4.0 / 6.0 - 0.25) / 1.0, rel=1e-9)
    assert ind.velocity_error == -1.0  # ω_SD = 0: (0 − 3.6)/3.6
    assert ind.score_deficit == pytest.approx(1.0)  # (80 − 60)/20
    assert delta_k(ind) == pytest.approx(0.04 * (4 / 6 - 0.25) - 0.02 + 0.04, rel=1e-9)
    # adapt() accepts the TaskMetrics directly and stores the inputs it used
    rec = adapt(m, Difficulty.from_task(TaskParameters()))
    assert rec.inputs.band_error_rad == m.theta_bar_rad
    assert rec.inputs.velocity_error_rad_s == m.omega_sd_rad_s
    assert rec.inputs.score == 60.0


def test_metric_choice_is_honoured() -> None:
    ref = generate_reference(TaskParameters())
    d = ref.band_width_rad
    th = ref.theta_ref_rad + 2.0 * d / 3.0
    w = ref.omega_ref_rad_s
    base = M.compute_task_metrics(ref.t_s, ref.theta_ref_rad, w, th, th, w, w, d)
    m = dataclasses.replace(
        base, theta_bar_rad=0.01, theta_sd_rad=0.02, omega_sd_rad_s=0.3, omega_md_rad_s=0.4
    )
    assert indicator_inputs(m).band_error_rad == 0.01
    assert indicator_inputs(m).velocity_error_rad_s == 0.3
    cfg = AdaptationConfig(
        band_metric=BandErrorMetric.THETA_SD, velocity_metric=VelocityErrorMetric.OMEGA_MD
    )
    assert indicator_inputs(m, cfg).band_error_rad == 0.02
    assert indicator_inputs(m, cfg).velocity_error_rad_s == 0.4
    # non-finite or negative metrics are refused, naming the field
    with pytest.raises(ValidationError) as err:
        indicator_inputs(dataclasses.replace(m, score=math.nan))
    assert ("score",) in field_locs(err.value)
    with pytest.raises(ValidationError) as err:
        indicator_inputs(dataclasses.replace(m, theta_bar_rad=-0.1))
    assert ("band_error_rad",) in field_locs(err.value)


def test_indicator_ranges_and_saturation() -> None:
    lo = compute_indicators(inputs(0.0, 0.0, 100.0))
    assert lo.as_tuple() == (-0.25, -1.0, -1.0)
    hi = compute_indicators(inputs(50.0, 500.0, 0.0))
    assert hi.as_tuple() == (1.0, 1.0, 1.0)
    assert delta_k_range() == pytest.approx((-0.07, 0.10))
    assert delta_k(lo) == pytest.approx(-0.07) and delta_k(hi) == pytest.approx(0.10)


# ------------------------------------------------------------------ target, direction


def test_no_change_at_target_performance() -> None:
    before = Difficulty(band_width_deg=5.5, speed_dps=6.25, peak_scale=0.9)
    rec = adapt(AT_TARGET, before)
    assert rec.indicators.as_tuple() == (0.0, 0.0, 0.0)
    assert rec.delta_k == 0.0
    assert rec.after == before  # exactly: value·e^0
    assert rec.clipped_at == {}
    assert rec.direction == "unchanged"


@pytest.mark.parametrize(
    "worse",
    [inputs(band_deg=0.6), inputs(vel_dps=4.5), inputs(score=71.0), inputs(0.3, 3.7, 79.0)],
)
def test_worse_than_target_makes_next_task_easier(worse: IndicatorInputs) -> None:
    before = Difficulty()
    rec = adapt(worse, before)
    assert rec.delta_k > 0 and rec.direction == "easier"
    assert rec.after.band_width_deg > before.band_width_deg
    assert rec.after.speed_dps < before.speed_dps
    assert rec.after.peak_scale < before.peak_scale


@pytest.mark.parametrize("better", [inputs(band_deg=0.1), inputs(vel_dps=2.0), inputs(score=95.0)])
def test_better_than_target_makes_next_task_harder(better: IndicatorInputs) -> None:
    before = Difficulty()
    rec = adapt(better, before)
    assert rec.delta_k < 0 and rec.direction == "harder"
    assert rec.after.band_width_deg < before.band_width_deg
    assert rec.after.speed_dps > before.speed_dps
    assert rec.after.peak_scale > before.peak_scale


def test_monotone_along_each_indicator() -> None:
    before = Difficulty()
    for series in (
        [inputs(band_deg=x) for x in (0.0, 0.2, 0.4, 0.8, 1.2, 2.0)],
        [inputs(vel_dps=x) for x in (0.0, 2.0, 3.6, 5.0, 7.0, 9.0)],
        [inputs(score=s) for s in (100.0, 90.0, 80.0, 70.0, 60.0, 30.0)],
    ):
        recs = [adapt(x, before) for x in series]
        dks = [r.delta_k for r in recs]
        assert dks == sorted(dks) and dks[0] < dks[-1]
        widths = [r.after.band_width_deg for r in recs]
        speeds = [r.after.speed_dps for r in recs]
        assert widths == sorted(widths)
        assert speeds == sorted(speeds, reverse=True)


def test_closed_loop_converges_to_target_score() -> None:
    """A synthetic subject with θ_rms = 0.25·v (deg): score = 100 − 15·v/d.

    Only the score indicator is weighted; the fixed point is S* = 80, i.e.
    v/d = 4/3. A sign error anywhere would drive it to a bound instead.
    """
    cfg = AdaptationConfig(weight_band=0.0, weight_velocity=0.0, weight_score=0.2)
    diff = Difficulty(band_width_deg=3.0, speed_dps=12.0, peak_scale=1.0)  # score 40
    scores = []
    for _ in range(80):
        score = max(0.0, min(100.0, 100.0 - 15.0 * diff.speed_dps / diff.band_width_deg))
        scores.append(score)
        diff = adapt(inputs(score=score), diff, cfg).after
    assert scores[0] == 40.0
    assert scores[-1] == pytest.approx(80.0, abs=0.5)
    assert diff.speed_dps / diff.band_width_deg == pytest.approx(4 / 3, rel=0.03)


# ------------------------------------------------------------------ bounds and clipping


def test_clipped_at_bounds() -> None:
    bounds = DifficultyBounds()
    at_max = Difficulty(band_width_deg=10.0, speed_dps=4.0, peak_scale=0.5)  # easiest corner
    rec = adapt(inputs(5.0, 50.0, 0.0), at_max, bounds=bounds)  # worst task: Δk = +0.1
    assert rec.delta_k == pytest.approx(0.10)
    assert rec.after == at_max
    assert rec.clipped_at == {"band_width_deg": "max", "speed_dps": "min", "peak_scale": "min"}
    assert rec.clipped
    # near a bound: only the parameter that would cross is held
    near = Difficulty(band_width_deg=9.5, speed_dps=8.0, peak_scale=1.0)
    rec = adapt(inputs(5.0, 50.0, 0.0), near, bounds=bounds)
    assert rec.after.band_width_deg == 10.0  # 9.5·e^0.1 = 10.50 > 10
    assert rec.after.speed_dps == pytest.approx(8.0 * math.exp(-0.1))
    assert rec.clipped_at == {"band_width_deg": "max"}


def test_repeated_tasks_walk_to_the_bounds_and_stay() -> None:
    bounds = DifficultyBounds()
    diff = Difficulty()
    for _ in range(60):
        diff = adapt(inputs(5.0, 50.0, 0.0), diff, bounds=bounds).after
    assert diff == Difficulty(band_width_deg=10.0, speed_dps=4.0, peak_scale=0.5)
    for _ in range(80):
        diff = adapt(inputs(0.0, 0.0, 100.0), diff, bounds=bounds).after
    assert diff == Difficulty(band_width_deg=2.0, speed_dps=16.0, peak_scale=1.2)


def test_tightened_bounds_clip_without_performance_change() -> None:
    bounds = DifficultyBounds(speed_min_dps=5.0, speed_max_dps=7.0)
    rec = adapt(AT_TARGET, Difficulty(speed_dps=8.0), bounds=bounds)
    assert rec.delta_k == 0.0
    assert rec.after.speed_dps == 7.0
    assert rec.clipped_at == {"speed_dps": "max"}


def test_zero_gain_holds_a_parameter() -> None:
    cfg = AdaptationConfig(gain_speed=0.0, gain_peak_scale=0.5)
    rec = adapt(inputs(score=60.0), Difficulty(), cfg)
    assert rec.after.speed_dps == 8.0
    assert math.log(rec.after.band_width_deg / 4.0) == pytest.approx(rec.delta_k)
    assert math.log(rec.after.peak_scale) == pytest.approx(-0.5 * rec.delta_k)


def test_step_difficulty_survives_huge_delta_k() -> None:
    wide_steps = DifficultyBounds(
        band_width_max_step_deg=100.0, speed_max_step_dps=100.0, peak_scale_max_step=100.0
    )
    for dk, corner in ((1e300, (10.0, 4.0, 0.5)), (-1e300, (2.0, 16.0, 1.2))):
        after, clipped = step_difficulty(Difficulty(), dk, wide_steps)
        assert (after.band_width_deg, after.speed_dps, after.peak_scale) == corner
        assert clipped == {
            "band_width_deg": "min" if dk < 0 else "max",
            "speed_dps": "max" if dk < 0 else "min",
            "peak_scale": "max" if dk < 0 else "min",
        }
    with pytest.raises(ValueError, match="delta_k must be finite"):
        step_difficulty(Difficulty(), math.nan)


def test_each_parameter_moves_at_most_its_step_per_task() -> None:
    # Defaults: d 4 deg, v 8 deg/s, s 1.0; steps 1 deg, 2 deg/s, 0.2 (hand-computed corners).
    after, clipped = step_difficulty(Difficulty(), 1e300)
    assert (after.band_width_deg, after.speed_dps, after.peak_scale) == pytest.approx(
        (5.0, 6.0, 0.8)
    )
    assert clipped == {"band_width_deg": "step", "speed_dps": "step", "peak_scale": "step"}
    # A small Δk stays under every step: d·e^0.05 = 4.2051 deg, nothing held.
    after, clipped = step_difficulty(Difficulty(), 0.05)
    assert after.band_width_deg == pytest.approx(4.0 * math.exp(0.05))
    assert clipped == {}


def test_bounds_win_over_the_step() -> None:
    # A difficulty outside tightened bounds goes straight back in, farther than one step.
    tight = DifficultyBounds(band_width_min_deg=8.0, band_width_max_deg=9.0)
    after, clipped = step_difficulty(Difficulty(band_width_deg=4.0), 0.0, tight)
    assert after.band_width_deg == 8.0
    assert clipped["band_width_deg"] == "min"


@pytest.mark.parametrize(
    "field", ["band_width_max_step_deg", "speed_max_step_dps", "peak_scale_max_step"]
)
@pytest.mark.parametrize("value", [0.0, -1.0])
def test_a_step_of_zero_or_below_names_the_field(field: str, value: float) -> None:
    with pytest.raises(ValidationError, match=field):
        DifficultyBounds(**{field: value})


# ------------------------------------------------------------------ validation


@pytest.mark.parametrize(
    ("model", "kwargs", "field"),
    [
        (
            DifficultyBounds,
            {"band_width_min_deg": 5.0, "band_width_max_deg": 3.0},
            "band_width_max_deg",
        ),
        (DifficultyBounds, {"speed_min_dps": 8.0, "speed_max_dps": 8.0}, "speed_max_dps"),
        (DifficultyBounds, {"peak_scale_min": 1.3}, "peak_scale_max"),
        (DifficultyBounds, {"speed_min_dps": 0.0}, "speed_min_dps"),
        (DifficultyBounds, {"band_width_min_deg": -1.0}, "band_width_min_deg"),
        (DifficultyBounds, {"speed_max_dps": math.inf}, "speed_max_dps"),
        (DifficultyBounds, {"peak_scale_min": math.nan}, "peak_scale_min"),
        (DifficultyBounds, {"speed_dps": 8.0}, "speed_dps"),  # extra="forbid"
        (AdaptationConfig, {"weight_velocity": -0.02}, "weight_velocity"),
        (AdaptationConfig, {"band_error_threshold_rad": 0.0}, "band_error_threshold_rad"),
        (AdaptationConfig, {"score_target": 120.0}, "score_target"),
        (AdaptationConfig, {"gain_speed": math.nan}, "gain_speed"),
        (AdaptationConfig, {"band_metric": "theta_md"}, "band_metric"),
        (AdaptationConfig, {"weigth_band": 0.1}, "weigth_band"),
        (Difficulty, {"band_width_deg": 0.0}, "band_width_deg"),
        (Difficulty, {"peak_scale": math.inf}, "peak_scale"),
        (
            IndicatorInputs,
            {"band_error_rad": 0.0, "velocity_error_rad_s": 0.0, "score": 101.0},
            "score",
        ),
        (
            IndicatorInputs,
            {"band_error_rad": -1e-3, "velocity_error_rad_s": 0.0, "score": 50.0},
            "band_error_rad",
        ),
        (
            RangeOfMotion,
            {
                "theta_1_min_rad": 1.0,
                "theta_1_max_rad": 0.5,
                "theta_2_min_rad": 0.0,
                "theta_2_max_rad": 1.0,
            },
            "theta_1_max_rad",
        ),
        (
            RangeOfMotion,
            {
                "theta_1_min_rad": 0.0,
                "theta_1_max_rad": 4.0,
                "theta_2_min_rad": 0.0,
                "theta_2_max_rad": 1.0,
            },
            "theta_1_max_rad",
        ),
        (
            RangeOfMotion,
            {
                "theta_1_min_rad": 0.0,
                "theta_1_max_rad": 1.0,
                "theta_2_min_rad": math.nan,
                "theta_2_max_rad": 1.0,
            },
            "theta_2_min_rad",
        ),
    ],
)
def test_validation_errors_name_the_field(
    model: type[object], kwargs: dict[str, object], field: str
) -> None:
    with pytest.raises(ValidationError) as err:
        model(**kwargs)
    assert (field,) in field_locs(err.value)
    assert field in str(err.value)


def test_min_above_max_message_names_both_fields() -> None:
    with pytest.raises(ValidationError) as err:
        DifficultyBounds(band_width_min_deg=5.0, band_width_max_deg=3.0)
    msg = err.value.errors()[0]["msg"]
    assert "band_width_max_deg=3 must be above band_width_min_deg=5" in msg


def test_models_are_frozen() -> None:
    b = DifficultyBounds()
    with pytest.raises(ValidationError):
        b.speed_max_dps = 30.0


# ------------------------------------------------------------------ the record


def test_record_round_trips_and_explains_itself() -> None:
    limits = subject_limits(RangeOfMotion.from_degrees(-10.0, 100.0, -5.0, 70.0))
    rec = adapt(inputs(0.5, 5.0, 70.0), Difficulty(), next_task=TaskParameters(), limits=limits)
    text = rec.model_dump_json()
    again = AdjustmentRecord.model_validate_json(text)
    assert again == rec
    data = json.loads(text)
    assert set(data) == {
        "version",
        "inputs",
        "config",
        "bounds",
        "indicators",
        "contributions",
        "delta_k",
        "before",
        "after",
        "clipped_at",
        "next_task",
    }
    # the contributions are the terms of Eq. 15 and add up to Δk
    assert sum(rec.contributions.as_tuple()) == pytest.approx(rec.delta_k, rel=1e-12)
    assert rec.config.weights == (0.04, 0.02, 0.04)
    # a stored record with an unknown key is refused, not silently read
    data["inputs"]["extra"] = 1
    with pytest.raises(ValidationError):
        AdjustmentRecord.model_validate(data)


def test_adapt_refuses_limits_without_next_task() -> None:
    limits = subject_limits(RangeOfMotion.from_degrees(0.0, 90.0, 0.0, 90.0))
    with pytest.raises(ValueError, match="pass next_task"):
        adapt(AT_TARGET, Difficulty(), limits=limits)


# ------------------------------------------------------------------ subject range


def test_limits_and_task_window_by_hand() -> None:
    rom = RangeOfMotion.from_degrees(-10.0, 100.0, -5.0, 95.0)
    assert rom.source is RomSource.THERAPIST
    limits = subject_limits(rom)
    assert limits.margin_rad == DEFAULT_TASK_MARGIN_RAD == rad(3.0)
    # position limits are the range itself, per terminal, named as SafetyLimits' fields
    assert limits.position_limits_rad() == pytest.approx(
        {
            "theta_1_min_rad": rad(-10.0),
            "theta_1_max_rad": rad(100.0),
            "theta_2_min_rad": rad(-5.0),
            "theta_2_max_rad": rad(95.0),
        }
    )
    assert limits.position_limits_deg() == pytest.approx(
        {
            "theta_1_min_deg": -10.0,
            "theta_1_max_deg": 100.0,
            "theta_2_min_deg": -5.0,
            "theta_2_max_deg": 95.0,
        }
    )
    # shared [−5, 95]°, less 3° margin and d/2 = 2° each side: [0, 90]°
    assert limits.task_window_deg(4.0) == pytest.approx((0.0, 90.0))
    assert limits.task_window_deg(10.0) == pytest.approx((3.0, 87.0))
    with pytest.raises(ValueError, match="does not fit the shared range"):
        limits.task_window_deg(95.0)


def test_no_room_for_a_task_is_refused() -> None:
    rom = RangeOfMotion.from_degrees(0.0, 40.0, 35.0, 80.0)  # shared [35, 40]°
    with pytest.raises(ValidationError, match="no room for a task"):
        SubjectLimits(rom=rom, margin_rad=rad(3.0))
    assert SubjectLimits(rom=rom, margin_rad=rad(2.0)).task_window_deg(0.5) == pytest.approx(
        (37.25, 37.75)
    )


def test_rom_from_assessment_traces() -> None:
    t = np.linspace(0.0, 10.0, 1001)
    th1 = 0.8 + 0.7 * np.sin(t)  # [0.1, 1.5] rad
    th2 = 0.7 + 0.6 * np.sin(t)  # [0.1, 1.3] rad
    rom = RangeOfMotion.from_assessment(th1, th2)
    assert rom.source is RomSource.ASSESSMENT
    assert rom.theta_1_min_rad == pytest.approx(0.1, abs=1e-4)
    assert rom.theta_1_max_rad == pytest.approx(1.5, abs=1e-4)
    assert rom.common_rad == pytest.approx((0.1, 1.3), abs=1e-4)
    with pytest.raises(ValueError, match="non-empty"):
        RangeOfMotion.from_assessment([], th2)
    with pytest.raises(ValueError, match="NaN"):
        RangeOfMotion.from_assessment(th1, np.append(th2, np.nan))
    with pytest.raises(ValidationError) as err:
        RangeOfMotion.from_assessment(np.full(10, 0.3), th2)  # no motion on side 1
    assert ("theta_1_max_rad",) in field_locs(err.value)


def test_peaks_held_inside_the_range() -> None:
    limits = subject_limits(RangeOfMotion.from_degrees(-10.0, 100.0, -5.0, 70.0))
    # window for d = 4°: [−5 + 5, 70 − 5] = [0, 65]°; the 75° peak is held at 65°
    fitted = fit_task_to_range(TaskParameters(), limits)
    assert fitted.task.peaks_deg == pytest.approx([60.0, 65.0, 50.0])
    assert fitted.clamped_peaks == (1,)
    assert fitted.duration_shrink == 1.0
    assert fitted.task.rom_violations(0.0, 65.0) == []
    # a larger scale pushes more peaks to the window edge, never past it
    big = apply_difficulty(TaskParameters(), Difficulty(peak_scale=1.2), limits)
    assert big.task.peaks_deg == pytest.approx([65.0, 65.0, 60.0])
    assert big.clamped_peaks == (0, 1)


def test_base_outside_range_or_wrong_side_is_refused() -> None:
    limits = subject_limits(RangeOfMotion.from_degrees(10.0, 100.0, 10.0, 100.0))
    with pytest.raises(ValueError, match="base_angle_deg=0 lies outside"):
        fit_task_to_range(TaskParameters(), limits)
    # a downward task (peaks below the base) with the window wholly above the base
    down = TaskParameters(base_angle_deg=14.0, peaks_deg=[5.0, 0.0])
    with pytest.raises(ValueError, match="no room for motion"):
        fit_task_to_range(down, limits)


def test_slow_speed_shrinks_amplitudes_to_keep_the_duration() -> None:
    # 4 °/s: ramps 2·185/4 = 92.5 s but only 70 − 2 − 6·1 = 62 s are free → × 62/92.5
    realised = apply_difficulty(TaskParameters(), Difficulty(speed_dps=4.0))
    assert realised.duration_shrink == pytest.approx(62.0 / 92.5, rel=1e-9)
    assert realised.task.peaks_deg == pytest.approx(
        [60 * 62 / 92.5, 75 * 62 / 92.5, 50 * 62 / 92.5], rel=1e-9
    )
    assert realised.task.duration_s == 70.0
    assert realised.task.dwell_s == pytest.approx(1.0, abs=1e-9)
    assert realised.task.speed_dps == 4.0


def test_next_task_carries_the_adapted_parameters() -> None:
    rec = adapt(inputs(0.5, 5.0, 70.0), Difficulty(), next_task=TaskParameters())
    assert rec.next_task is not None
    task = rec.next_task.task
    assert task.band_width_deg == rec.after.band_width_deg
    assert task.speed_dps == rec.after.speed_dps
    assert task.peaks_deg == pytest.approx([p * rec.after.peak_scale for p in (60, 75, 50)])
    assert task.duration_s == 70.0 and task.base_angle_deg == 0.0


# ------------------------------------------------------------------ properties


@st.composite
def bounds_strategy(draw: st.DrawFn) -> DifficultyBounds:
    def pair(lo: float, hi: float) -> tuple[float, float]:
        a = draw(st.floats(lo, hi))
        b = draw(st.floats(lo, hi))
        assume(a != b)
        return (min(a, b), max(a, b))

    d = pair(0.1, 30.0)
    v = pair(0.5, 60.0)
    s = pair(0.05, 3.0)
    return DifficultyBounds(
        band_width_min_deg=d[0],
        band_width_max_deg=d[1],
        speed_min_dps=v[0],
        speed_max_dps=v[1],
        peak_scale_min=s[0],
        peak_scale_max=s[1],
        band_width_max_step_deg=draw(st.floats(0.01, 50.0)),
        speed_max_step_dps=draw(st.floats(0.01, 100.0)),
        peak_scale_max_step=draw(st.floats(0.001, 5.0)),
    )


configs = st.builds(
    AdaptationConfig,
    band_metric=st.sampled_from(BandErrorMetric),
    band_error_target_rad=st.floats(0.0, 1.0),
    band_error_threshold_rad=st.floats(1e-6, 1.0),
    velocity_metric=st.sampled_from(VelocityErrorMetric),
    velocity_error_target_rad_s=st.floats(0.0, 5.0),
    velocity_error_threshold_rad_s=st.floats(1e-6, 5.0),
    score_target=st.floats(0.0, 100.0),
    score_threshold=st.floats(1e-3, 100.0),
    weight_band=st.floats(0.0, 1.0),
    weight_velocity=st.floats(0.0, 1.0),
    weight_score=st.floats(0.0, 1.0),
    gain_band_width=st.floats(0.0, 10.0),
    gain_speed=st.floats(0.0, 10.0),
    gain_peak_scale=st.floats(0.0, 10.0),
)
errors_rad = st.floats(0.0, 1e6)
scores = st.floats(0.0, 100.0)
input_strategy = st.builds(
    IndicatorInputs, band_error_rad=errors_rad, velocity_error_rad_s=errors_rad, score=scores
)
difficulties = st.builds(
    Difficulty,
    band_width_deg=st.floats(1e-3, 1e3),
    speed_dps=st.floats(1e-3, 1e3),
    peak_scale=st.floats(1e-3, 1e3),
)


BOUND_FIELD = {
    ("band_width_deg", "min"): "band_width_min_deg",
    ("band_width_deg", "max"): "band_width_max_deg",
    ("speed_dps", "min"): "speed_min_dps",
    ("speed_dps", "max"): "speed_max_dps",
    ("peak_scale", "min"): "peak_scale_min",
    ("peak_scale", "max"): "peak_scale_max",
}


@given(input_strategy, difficulties, configs, bounds_strategy())
@settings(max_examples=200, deadline=None)
def test_outputs_finite_and_within_bounds(
    x: IndicatorInputs, before: Difficulty, cfg: AdaptationConfig, bounds: DifficultyBounds
) -> None:
    rec = adapt(x, before, cfg, bounds)
    assert all(math.isfinite(e) and -1.0 <= e <= 1.0 for e in rec.indicators.as_tuple())
    assert math.isfinite(rec.delta_k)
    lo, hi = delta_k_range(cfg)
    assert lo - 1e-12 <= rec.delta_k <= hi + 1e-12
    assert rec.after.within(bounds)
    step_field = {
        "band_width_deg": "band_width_max_step_deg",
        "speed_dps": "speed_max_step_dps",
        "peak_scale": "peak_scale_max_step",
    }
    for name in step_field:
        # no parameter moves more than its step, unless it had to come back inside the bounds
        if before.within(bounds):
            moved = abs(getattr(rec.after, name) - getattr(before, name))
            assert moved <= getattr(bounds, step_field[name]) * (1 + 1e-12)
    for name, side in rec.clipped_at.items():
        if side == "step":  # held at one step from where it was
            moved = abs(getattr(rec.after, name) - getattr(before, name))
            assert moved == pytest.approx(getattr(bounds, step_field[name]))
        else:  # a clipped parameter sits exactly on the bound that held it
            assert getattr(rec.after, name) == getattr(bounds, BOUND_FIELD[name, side])
    if before.within(bounds) and rec.delta_k == 0.0:
        assert rec.after == before and rec.clipped_at == {}


@given(input_strategy, input_strategy, configs, bounds_strategy())
@settings(max_examples=200, deadline=None)
def test_worse_performance_never_gives_a_harder_task(
    a: IndicatorInputs, b: IndicatorInputs, cfg: AdaptationConfig, bounds: DifficultyBounds
) -> None:
    better = IndicatorInputs(
        band_error_rad=min(a.band_error_rad, b.band_error_rad),
        velocity_error_rad_s=min(a.velocity_error_rad_s, b.velocity_error_rad_s),
        score=max(a.score, b.score),
    )
    worse = IndicatorInputs(
        band_error_rad=max(a.band_error_rad, b.band_error_rad),
        velocity_error_rad_s=max(a.velocity_error_rad_s, b.velocity_error_rad_s),
        score=min(a.score, b.score),
    )
    before = Difficulty()
    rb, rw = adapt(better, before, cfg, bounds), adapt(worse, before, cfg, bounds)
    assert rw.delta_k >= rb.delta_k
    assert rw.after.band_width_deg >= rb.after.band_width_deg
    assert rw.after.speed_dps <= rb.after.speed_dps
    assert rw.after.peak_scale <= rb.after.peak_scale


@given(st.floats(-1e308, 1e308), difficulties, bounds_strategy())
@settings(max_examples=100, deadline=None)
def test_step_within_bounds_for_any_finite_delta_k(
    dk: float, before: Difficulty, bounds: DifficultyBounds
) -> None:
    after, _ = step_difficulty(before, dk, bounds, AdaptationConfig(gain_speed=10.0))
    assert after.within(bounds)


@given(
    lo1=st.floats(-90.0, 60.0),
    span1=st.floats(30.0, 150.0),
    offset=st.floats(-20.0, 20.0),
    span2=st.floats(30.0, 150.0),
    upward=st.booleans(),
    base_frac=st.floats(0.0, 0.5),
    amplitudes=st.lists(st.floats(1.0, 120.0), min_size=1, max_size=4),
    diff=st.builds(
        Difficulty,
        band_width_deg=st.floats(0.5, 10.0),
        speed_dps=st.floats(2.0, 30.0),
        peak_scale=st.floats(0.1, 3.0),
    ),
)
@settings(max_examples=150, deadline=None)
def test_realised_task_never_leaves_the_range(
    lo1: float,
    span1: float,
    offset: float,
    span2: float,
    upward: bool,
    base_frac: float,
    amplitudes: list[float],
    diff: Difficulty,
) -> None:
    """No adapted task asks for motion (band included) beyond the range less the margin."""
    lo2 = lo1 + offset
    rom = RangeOfMotion.from_degrees(lo1, min(lo1 + span1, 180.0), lo2, min(lo2 + span2, 180.0))
    limits = subject_limits(rom)  # spans ≥ 30°, overlap ≥ 10°: always room for the margin
    common_lo, common_hi = (math.degrees(a) for a in rom.common_rad)
    margin = math.degrees(limits.margin_rad)
    try:
        w_lo, w_hi = limits.task_window_deg(diff.band_width_deg)
    except ValueError:
        event("band too wide: refused")
        assert common_hi - common_lo <= 2 * margin + diff.band_width_deg
        return
    # the base inside the window, with room towards the peaks
    width = w_hi - w_lo
    base = w_lo + base_frac * width if upward else w_hi - base_frac * width
    sign = 1.0 if upward else -1.0
    peaks = [base + sign * a for a in amplitudes]
    duration = 2.0 + 2.0 * sum(amplitudes) / 8.0 + 2.0 * len(peaks) + 5.0
    nominal = TaskParameters(base_angle_deg=base, peaks_deg=peaks, duration_s=duration)
    realised = apply_difficulty(nominal, diff, limits)
    event(f"peaks held: {len(realised.clamped_peaks) > 0}")
    event(f"amplitudes shrunk: {realised.duration_shrink < 1.0}")
    task = realised.task
    assert task.band_width_deg == diff.band_width_deg and task.speed_dps == diff.speed_dps
    assert task.duration_s == duration and task.base_angle_deg == base
    for p in task.peaks_deg:
        assert w_lo - 1e-9 <= p <= w_hi + 1e-9
        assert (p - base) * sign > 0  # every period still moves, the same way
    # the sampled band θ_ref ± d/2 stays the margin inside the shared range
    ref = generate_reference(task, rate_hz=20.0)
    assert float(np.max(np.rad2deg(ref.theta_upper_rad))) <= common_hi - margin + 1e-9
    assert float(np.min(np.rad2deg(ref.theta_lower_rad))) >= common_lo + margin - 1e-9


def test_a_phase_carries_its_adaptive_bounds_and_refuses_bad_ones() -> None:
    from training.protocol import get_template
    from training.schemas import PhaseSpec

    nominal = get_template("training-1").phases[0].model_dump()
    phase = PhaseSpec.model_validate(
        {**nominal, "adaptive": {"bounds": {"band_width_min_deg": 3.0, "band_width_max_deg": 6.0}}}
    )
    assert phase.adaptive is not None and phase.adaptive.bounds.band_width_max_deg == 6.0
    assert PhaseSpec.model_validate(nominal).adaptive is None
    with pytest.raises(ValidationError, match="band_width_max_deg=3 must be above"):
        PhaseSpec.model_validate(
            {
                **nominal,
                "adaptive": {"bounds": {"band_width_min_deg": 5.0, "band_width_max_deg": 3}},
            }
        )
    with pytest.raises(ValidationError, match="speed_max_step_dps"):
        PhaseSpec.model_validate({**nominal, "adaptive": {"bounds": {"speed_max_step_dps": 0}}})
