"""The virtual subject's impairment falls with practice across sessions, towards a floor
(issue 16 item 5): what a multi-session batch run relies on to show progress."""

from __future__ import annotations

import itertools
import math

import pytest

from gateway.rig.sim.subject import SubjectConfig, VirtualSubject


def subject(**kw: object) -> VirtualSubject:
    return VirtualSubject(SubjectConfig.model_validate(kw))


def test_an_unimpaired_subject_has_no_excess_whatever_its_sessions() -> None:
    assert subject(prior_sessions=0).impairment_excess() == 0.0
    assert subject(prior_sessions=7).impairment_excess() == 0.0
    assert subject().learned_params() == subject(prior_sessions=3).learned_params()


def test_the_excess_falls_over_sessions_towards_the_floor() -> None:
    level, floor, tau = 0.8, 0.15, 1.0
    excess = [
        subject(
            impairment_level=level,
            impairment_floor=floor,
            session_learning_tau=tau,
            prior_sessions=k,
        ).impairment_excess()
        for k in range(6)
    ]
    assert excess[0] == pytest.approx(level)  # before any session: the whole excess
    assert all(a > b for a, b in itertools.pairwise(excess))
    assert excess[1] == pytest.approx(level * (floor + (1 - floor) * math.exp(-1 / tau)))
    assert excess[-1] > level * floor  # approaches the floor, never below it


def test_impairment_widens_the_aim_and_raises_the_noise() -> None:
    healthy = subject().learned_params()
    impaired = subject(impairment_level=1.0).learned_params()
    cfg = SubjectConfig()
    assert impaired.aim_drift_rad - healthy.aim_drift_rad == pytest.approx(
        math.radians(cfg.impairment_aim_drift_deg)
    )
    assert impaired.motor_noise_cv - healthy.motor_noise_cv == pytest.approx(
        cfg.impairment_noise_cv
    )
    # Everything else is practice within the session, as before.
    assert impaired.visual_delay_s == healthy.visual_delay_s


def test_impairment_is_bounded() -> None:
    with pytest.raises(ValueError, match="impairment_level"):
        SubjectConfig(impairment_level=1.5)
    with pytest.raises(ValueError, match="prior_sessions"):
        SubjectConfig(prior_sessions=-1)
