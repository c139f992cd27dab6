"""The backend's part of "the envelope only narrows" (issue 12 item 1).

A subject's range of motion and a session's position limits outside what the
rig can do (DUET_RIG_POSITION_*_DEG, default −30…150°) are 422s naming the
field in degrees; a session's stored limits are rig ∩ subject ROM ∩ requested;
a protocol that leaves them is refused before it is scheduled.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sqlalchemy.orm import Session, sessionmaker

from backend.app import create_app
from backend.db.models import Subject
from backend.settings import Settings
from tests.backend.conftest import login, make_user
from tests.conftest import TEST_SECRET, FakeClock
from training.protocol import get_template

RIG_MIN, RIG_MAX = -30.0, 150.0
_codes = itertools.count()


def _code() -> str:
    return f"E-{next(_codes)}"


@pytest.fixture
def rig(client: TestClient, admin_headers: dict[str, str]) -> dict[str, Any]:
    created = client.post("/api/v1/rigs", json={"name": "rig-env"}, headers=admin_headers)
    assert created.status_code == 201, created.text
    return created.json()


def _rom(lo1: float, hi1: float, lo2: float, hi2: float) -> dict[str, float]:
    return {
        "rom_left_min_deg": lo1,
        "rom_left_max_deg": hi1,
        "rom_right_min_deg": lo2,
        "rom_right_max_deg": hi2,
    }


def _limits(lo1: float, hi1: float, lo2: float, hi2: float) -> dict[str, float]:
    return {
        "theta_1_min_deg": lo1,
        "theta_1_max_deg": hi1,
        "theta_2_min_deg": lo2,
        "theta_2_max_deg": hi2,
    }


def _peak_protocol(peak_deg: float) -> dict[str, Any]:
    spec = get_template("quick-demo")
    phase = spec.phases[0]
    # fast enough that one period to ±180° fits the task duration
    task = phase.tasks[0].model_copy(update={"peaks_deg": [peak_deg], "speed_dps": 40.0})
    return spec.model_copy(
        update={"phases": [phase.model_copy(update={"tasks": [task]})]}
    ).model_dump(mode="json")


# ------------------------------------------------------------------ subjects
def test_subject_rom_outside_the_rig_is_422_naming_the_field_in_degrees(
    client: TestClient, therapist_headers: dict[str, str]
) -> None:
    r = client.post(
        "/api/v1/subjects",
        json={"code": _code(), **_rom(-180, 180, 0, 90)},
        headers=therapist_headers,
    )
    assert r.status_code == 422, r.text
    fields = r.json()["error"]["fields"]
    assert set(fields) == {"rom_left_min_deg", "rom_left_max_deg"}
    assert fields["rom_left_max_deg"] == "180° lies outside what the rig can do [-30, 150]°"
    # At the rig's limits exactly is fine.
    ok = client.post(
        "/api/v1/subjects",
        json={"code": _code(), **_rom(-30, 150, -30, 150)},
        headers=therapist_headers,
    )
    assert ok.status_code == 201, ok.text
    # An update is checked the same way, and nothing changes.
    sid = ok.json()["id"]
    bad = client.patch(
        f"/api/v1/subjects/{sid}", json={"rom_right_max_deg": 151}, headers=therapist_headers
    )
    assert bad.status_code == 422 and "rom_right_max_deg" in bad.json()["error"]["fields"]
    assert (
        client.get(f"/api/v1/subjects/{sid}", headers=therapist_headers).json()["rom_right_max_deg"]
        == 150
    )


def test_an_assessment_applied_as_rom_must_fit_the_rig(
    client: TestClient, therapist_headers: dict[str, str]
) -> None:
    sid = client.post("/api/v1/subjects", json={"code": _code()}, headers=therapist_headers).json()[
        "id"
    ]
    body = {"assessed_on": "2026-01-05", "assessor": "PT", **_rom(-10, 170, -10, 120)}
    r = client.post(
        f"/api/v1/subjects/{sid}/assessments?apply_rom=true", json=body, headers=therapist_headers
    )
    assert r.status_code == 422, r.text
    assert "rom_left_max_deg" in r.json()["error"]["fields"]
    # No partial record: neither the assessment nor the ROM was stored.
    assert (
        client.get(f"/api/v1/subjects/{sid}/assessments", headers=therapist_headers).json()["items"]
        == []
    )
    assert (
        client.get(f"/api/v1/subjects/{sid}", headers=therapist_headers).json()["rom_left_max_deg"]
        is None
    )


ranges = st.tuples(st.floats(-180, 180), st.floats(-180, 180)).map(sorted)


@given(left=ranges, right=ranges)
@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
def test_no_subject_record_holds_a_rom_the_rig_cannot_do(
    client: TestClient,
    therapist_headers: dict[str, str],
    left: list[float],
    right: list[float],
) -> None:
    body = {"code": _code(), **_rom(left[0], left[1], right[0], right[1])}
    r = client.post("/api/v1/subjects", json=body, headers=therapist_headers)
    inside = all(RIG_MIN <= v <= RIG_MAX for v in (*left, *right))
    ordered = left[0] < left[1] and right[0] < right[1]
    if inside and ordered:
        assert r.status_code == 201, r.text
    else:
        assert r.status_code == 422, r.text
        if not inside:
            assert all("°" in m for m in r.json()["error"]["fields"].values())


# ------------------------------------------------------------------ sessions
def test_session_limits_outside_the_rig_are_422(
    client: TestClient, therapist_headers: dict[str, str], rig: dict[str, Any]
) -> None:
    sid = client.post("/api/v1/subjects", json={"code": _code()}, headers=therapist_headers).json()[
        "id"
    ]
    r = client.post(
        "/api/v1/sessions",
        json={
            "subject_id": sid,
            "rig_id": rig["id"],
            "protocol_name": "quick-demo",
            "position_limits": _limits(-10, 175, -10, 100),
        },
        headers=therapist_headers,
    )
    assert r.status_code == 422, r.text
    assert r.json()["error"]["fields"] == {
        "position_limits.theta_1_max_deg": "175° lies outside what the rig can do [-30, 150]°"
    }


def _legacy_subject(session_factory: sessionmaker[Session], lo: float, hi: float) -> int:
    """A record from before the rule: stored directly, as an old database holds it."""
    with session_factory() as session, session.begin():
        subject = Subject(code=_code(), **_rom(lo, hi, lo, hi))
        session.add(subject)
        session.flush()
        return subject.id


def test_a_wide_legacy_rom_is_clamped_and_a_170_degree_peak_refused(
    client: TestClient,
    therapist_headers: dict[str, str],
    rig: dict[str, Any],
    session_factory: sessionmaker[Session],
) -> None:
    """The reproduction: ROM −180…180 and a protocol peak of 170°."""
    sid = _legacy_subject(session_factory, -180, 180)
    r = client.post(
        "/api/v1/sessions",
        json={"subject_id": sid, "rig_id": rig["id"], "protocol": _peak_protocol(170.0)},
        headers=therapist_headers,
    )
    assert r.status_code == 422, r.text
    assert r.json()["error"]["fields"] == {
        "protocol.phases.0.tasks.0": "peaks_deg[0]=170° outside the envelope [-30, 150]°"
    }
    ok = client.post(
        "/api/v1/sessions",
        json={"subject_id": sid, "rig_id": rig["id"], "protocol_name": "quick-demo"},
        headers=therapist_headers,
    )
    assert ok.status_code == 201, ok.text
    assert ok.json()["position_limits"] == _limits(-30, 150, -30, 150)


def test_the_assignment_carries_the_envelope_narrowed_by_the_rom_as_recorded_now(
    client: TestClient, therapist_headers: dict[str, str], rig: dict[str, Any]
) -> None:
    """Issue 14 item 2: the rig gets one envelope, not the subject's range-of-motion record;
    a range of motion corrected after scheduling still narrows it (the backend intersects)."""
    sid = client.post(
        "/api/v1/subjects",
        json={"code": _code(), **_rom(-10, 90, -5, 100)},
        headers=therapist_headers,
    ).json()["id"]
    created = client.post(
        "/api/v1/sessions",
        json={
            "subject_id": sid,
            "rig_id": rig["id"],
            "protocol_name": "quick-demo",
            "position_limits": _limits(0, 120, -20, 95),
        },
        headers=therapist_headers,
    )
    assert created.status_code == 201, created.text
    # Requested limits wider than the subject's ROM are narrowed to it.
    assert created.json()["position_limits"] == _limits(0, 90, -5, 95)

    def assignment() -> dict[str, Any]:
        beat = client.post(
            "/api/v1/rig/heartbeat",
            json={"gateway_version": "0.1.0", "rig_state": "inactive", "outbox_count": 0},
            headers={"Authorization": f"Bearer {rig['token']}"},
        )
        assert beat.status_code == 200, beat.text
        result: dict[str, Any] = beat.json()["assignment"]
        return result

    first = assignment()
    assert set(first) == {"session_id", "protocol", "position_limits", "start_difficulty"}
    assert first["position_limits"] == _limits(0, 90, -5, 95)
    patched = client.patch(
        f"/api/v1/subjects/{sid}", json=_rom(10, 80, -5, 100), headers=therapist_headers
    )
    assert patched.status_code == 200, patched.text
    assert assignment()["position_limits"] == _limits(10, 80, -5, 95)


def test_a_session_whose_limits_no_longer_meet_the_rom_is_not_offered(
    client: TestClient, therapist_headers: dict[str, str], rig: dict[str, Any]
) -> None:
    """The rig gets no envelope the subject's corrected range of motion rules out."""
    sid = client.post(
        "/api/v1/subjects",
        json={"code": _code(), **_rom(-10, 90, -5, 100)},
        headers=therapist_headers,
    ).json()["id"]
    created = client.post(
        "/api/v1/sessions",
        json={
            "subject_id": sid,
            "rig_id": rig["id"],
            "protocol_name": "quick-demo",
            "position_limits": _limits(0, 40, 0, 40),
        },
        headers=therapist_headers,
    )
    assert created.status_code == 201, created.text
    patched = client.patch(
        f"/api/v1/subjects/{sid}", json=_rom(50, 90, 50, 100), headers=therapist_headers
    )
    assert patched.status_code == 200, patched.text
    beat = client.post(
        "/api/v1/rig/heartbeat",
        json={"gateway_version": "0.1.0", "rig_state": "inactive", "outbox_count": 0},
        headers={"Authorization": f"Bearer {rig['token']}"},
    )
    assert beat.status_code == 200 and beat.json()["assignment"] is None


def test_the_rigs_reported_hard_limits_narrow_what_it_can_do(
    client: TestClient, therapist_headers: dict[str, str], rig: dict[str, Any]
) -> None:
    """The gateway reports settings ∩ firmware limits in its heartbeat; sessions fit them."""
    beat = client.post(
        "/api/v1/rig/heartbeat",
        json={
            "gateway_version": "0.1.0",
            "rig_state": "inactive",
            "outbox_count": 0,
            "detail": {"position_limits_deg": _limits(-10, 120, -10, 120)},
        },
        headers={"Authorization": f"Bearer {rig['token']}"},
    )
    assert beat.status_code == 200, beat.text
    sid = client.post(
        "/api/v1/subjects",
        json={"code": _code(), **_rom(-20, 140, -20, 140)},
        headers=therapist_headers,
    ).json()["id"]
    body = {"subject_id": sid, "rig_id": rig["id"], "protocol_name": "quick-demo"}
    r = client.post(
        "/api/v1/sessions",
        json={**body, "position_limits": _limits(0, 130, 0, 100)},
        headers=therapist_headers,
    )
    assert r.status_code == 422, r.text
    assert r.json()["error"]["fields"] == {
        "position_limits.theta_1_max_deg": "130° lies outside what the rig can do [-10, 120]°"
    }
    ok = client.post("/api/v1/sessions", json=body, headers=therapist_headers)
    assert ok.status_code == 201, ok.text
    assert ok.json()["position_limits"] == _limits(-10, 120, -10, 120)


def test_limits_sharing_no_range_are_422(
    client: TestClient, therapist_headers: dict[str, str], rig: dict[str, Any]
) -> None:
    sid = client.post(
        "/api/v1/subjects",
        json={"code": _code(), **_rom(-10, 40, -10, 40)},
        headers=therapist_headers,
    ).json()["id"]
    r = client.post(
        "/api/v1/sessions",
        json={
            "subject_id": sid,
            "rig_id": rig["id"],
            "protocol_name": "quick-demo",
            "position_limits": _limits(50, 120, 50, 120),
        },
        headers=therapist_headers,
    )
    assert r.status_code == 422, r.text
    assert "share no range" in r.json()["error"]["fields"]["position_limits"]


@given(
    rom=st.tuples(ranges, ranges),
    requested=st.none() | st.tuples(ranges, ranges),
    peak=st.floats(-60, 179),
)
@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
def test_no_scheduled_session_is_wider_than_the_rig_or_the_subject(
    client: TestClient,
    therapist_headers: dict[str, str],
    rig: dict[str, Any],
    session_factory: sessionmaker[Session],
    rom: tuple[list[float], list[float]],
    requested: tuple[list[float], list[float]] | None,
    peak: float,
) -> None:
    (a, b), (c, d) = rom
    if not (a < b and c < d):
        return
    with session_factory() as session, session.begin():  # any ROM, even one from before
        subject = Subject(code=_code(), **_rom(a, b, c, d))
        session.add(subject)
        session.flush()
        sid = subject.id
    body: dict[str, Any] = {
        "subject_id": sid,
        "rig_id": rig["id"],
        "protocol": _peak_protocol(peak),
    }
    if requested is not None:
        (e, f), (g, h) = requested
        body["position_limits"] = _limits(e, f, g, h)
    r = client.post("/api/v1/sessions", json=body, headers=therapist_headers)
    assert r.status_code in (201, 422), r.text
    if r.status_code == 422:
        return
    lim = r.json()["position_limits"]
    for k, (lo, hi) in ((1, (a, b)), (2, (c, d))):
        got_lo, got_hi = lim[f"theta_{k}_min_deg"], lim[f"theta_{k}_max_deg"]
        assert RIG_MIN <= got_lo < got_hi <= RIG_MAX
        assert lo <= got_lo and got_hi <= hi
        if requested is not None:
            req_lo, req_hi = requested[k - 1]
            assert req_lo <= got_lo and got_hi <= req_hi
    common = (
        max(lim["theta_1_min_deg"], lim["theta_2_min_deg"]),
        min(lim["theta_1_max_deg"], lim["theta_2_max_deg"]),
    )
    assert common[0] <= peak <= common[1]


# ------------------------------------------------------------------ the setting
def test_the_rig_capability_comes_from_the_settings(
    database_url: str,
    tmp_path: Path,
    db_engine: Any,
    session_factory: sessionmaker[Session],
    clock: FakeClock,
) -> None:
    narrow = Settings(
        env="test",
        database_url=database_url,
        secret_key=TEST_SECRET,
        recordings_dir=tmp_path / "rec",
        rig_position_min_deg=0.0,
        rig_position_max_deg=120.0,
    )
    assert narrow.rig_envelope.to_deg()["theta_2_max_deg"] == 120.0
    app = create_app(
        narrow,
        engine=db_engine,
        session_factory=session_factory,
        clock=clock,
        bootstrap_admin=False,
    )
    with TestClient(app) as c:
        make_user(session_factory, "t2@clinic.test", "therapist")
        headers = login(c, "t2@clinic.test")
        r = c.post(
            "/api/v1/subjects", json={"code": _code(), **_rom(0, 130, 0, 100)}, headers=headers
        )
        assert r.status_code == 422
        assert r.json()["error"]["fields"]["rom_left_max_deg"] == (
            "130° lies outside what the rig can do [0, 120]°"
        )
    with pytest.raises(ValueError, match="rig_position_min_deg"):
        Settings(
            env="test",
            database_url=database_url,
            secret_key=TEST_SECRET,
            rig_position_min_deg=100.0,
            rig_position_max_deg=90.0,
        )
    assert math.isclose(
        Settings(
            env="test", database_url=database_url, secret_key=TEST_SECRET
        ).rig_position_max_deg,
        RIG_MAX,
    )
