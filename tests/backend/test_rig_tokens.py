"""Issue 14 item 2: rig tokens are scoped, hand out only what the controller needs, and can be
listed, rotated and revoked (API and CLI), with their last use shown."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from tests.conftest import FakeClock

SUBJECT = {
    "code": "RT-100",
    "impaired_side": "left",
    "diagnosis": "stroke",
    "year_of_birth": 1950,
    "rom_left_min_deg": -10,
    "rom_left_max_deg": 90,
    "rom_right_min_deg": -5,
    "rom_right_max_deg": 100,
}
BEAT = {"gateway_version": "0.1.0", "rig_state": "inactive", "outbox_count": 0}


def _rig(client: TestClient, admin_headers: dict[str, str], name: str) -> dict[str, Any]:
    created = client.post("/api/v1/rigs", json={"name": name}, headers=admin_headers)
    assert created.status_code == 201, created.text
    body: dict[str, Any] = created.json()
    return body


def _bearer(token: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}


@pytest.fixture
def rig(client: TestClient, admin_headers: dict[str, str]) -> dict[str, Any]:
    return _rig(client, admin_headers, "rig-scope")


@pytest.fixture
def subject(client: TestClient, therapist_headers: dict[str, str]) -> dict[str, Any]:
    created = client.post("/api/v1/subjects", json=SUBJECT, headers=therapist_headers)
    assert created.status_code == 201, created.text
    body: dict[str, Any] = created.json()
    return body


def _open(client: TestClient, token: str, **who: Any) -> Any:
    return client.post(
        "/api/v1/rig/sessions", json={**who, "protocol_name": "quick-demo"}, headers=_bearer(token)
    )


def test_a_rig_cannot_open_a_session_for_an_unassigned_subject_and_learns_nothing(
    client: TestClient,
    admin_headers: dict[str, str],
    therapist_headers: dict[str, str],
    rig: dict[str, Any],
    subject: dict[str, Any],
) -> None:
    token = rig["token"]
    unknown_code = _open(client, token, subject_code="NOPE-1")
    for existing in ("RT-100", "rt-100"):  # exists, case-blind, but not this rig's
        refused = _open(client, token, subject_code=existing)
        assert refused.status_code == unknown_code.status_code == 404
        assert refused.json() == unknown_code.json()
    assert unknown_code.json()["error"]["fields"] == {
        "subject_code": "not a subject assigned to this rig"
    }
    unknown_id = _open(client, token, subject_id=999_999)
    refused_id = _open(client, token, subject_id=subject["id"])
    assert refused_id.status_code == unknown_id.status_code == 404
    assert refused_id.json() == unknown_id.json()

    url = f"/api/v1/rigs/{rig['id']}/subjects/{subject['id']}"
    assigned = client.put(url, headers=therapist_headers)
    assert assigned.status_code == 201, assigned.text
    assert assigned.json()["subject_code"] == "RT-100"
    assert client.put(url, headers=therapist_headers).status_code == 200  # idempotent
    listed = client.get(f"/api/v1/rigs/{rig['id']}/subjects", headers=therapist_headers)
    assert [s["subject_id"] for s in listed.json()] == [subject["id"]]
    assert _open(client, token, subject_code="rt-100").status_code == 201
    assert _open(client, token, subject_id=subject["id"]).status_code == 201

    # Another rig still may not; unassigning closes it again.
    other = _rig(client, admin_headers, "rig-other")
    assert _open(client, other["token"], subject_code="RT-100").json() == unknown_code.json()
    assert client.delete(url, headers=therapist_headers).status_code == 204
    assert _open(client, token, subject_code="RT-100").json() == unknown_code.json()
    assert client.delete(url, headers=therapist_headers).status_code == 404

    # An assigned subject who is archived is refused the same way.
    client.put(url, headers=therapist_headers)
    archived = client.post(f"/api/v1/subjects/{subject['id']}/archive", headers=therapist_headers)
    assert archived.status_code == 200, archived.text
    assert _open(client, token, subject_code="RT-100").json() == unknown_code.json()
    # A rig token cannot edit assignments.
    assert client.put(url, headers=_bearer(token)).status_code == 401


def test_another_rigs_session_looks_like_an_unknown_one(
    client: TestClient,
    admin_headers: dict[str, str],
    therapist_headers: dict[str, str],
    rig: dict[str, Any],
    subject: dict[str, Any],
) -> None:
    created = client.post(
        "/api/v1/sessions",
        json={"subject_id": subject["id"], "rig_id": rig["id"], "protocol_name": "quick-demo"},
        headers=therapist_headers,
    )
    assert created.status_code == 201, created.text
    other = _rig(client, admin_headers, "rig-nosy")
    theirs = client.post(
        f"/api/v1/rig/sessions/{created.json()['id']}/status",
        json={"status": "running"},
        headers=_bearer(other["token"]),
    )
    unknown = client.post(
        "/api/v1/rig/sessions/00000000-0000-0000-0000-000000000000/status",
        json={"status": "running"},
        headers=_bearer(other["token"]),
    )
    assert theirs.status_code == unknown.status_code == 404
    assert theirs.json()["error"]["code"] == unknown.json()["error"]["code"]
    assert theirs.json()["error"].get("fields") == unknown.json()["error"].get("fields")


def test_the_rig_receives_only_what_the_controller_needs(
    client: TestClient,
    therapist_headers: dict[str, str],
    rig: dict[str, Any],
    subject: dict[str, Any],
) -> None:
    needed = {"session_id", "protocol", "position_limits", "start_difficulty"}
    client.put(f"/api/v1/rigs/{rig['id']}/subjects/{subject['id']}", headers=therapist_headers)
    opened = _open(client, rig["token"], subject_code="RT-100")
    assert opened.status_code == 201, opened.text
    assert set(opened.json()) == needed
    beat = client.post("/api/v1/rig/heartbeat", json=BEAT, headers=_bearer(rig["token"]))
    assignment = beat.json()["assignment"]
    assert set(assignment) == needed and assignment["session_id"] == opened.json()["session_id"]
    # The envelope it must enforce: the subject's range of motion ∩ the rig's.
    assert assignment["position_limits"] == {
        "theta_1_min_deg": -10,
        "theta_1_max_deg": 90,
        "theta_2_min_deg": -5,
        "theta_2_max_deg": 100,
    }
    for text in (opened.text, beat.text):
        for personal in ("RT-100", "impaired", "subject_rom", "stroke", "1950", "subject_code"):
            assert personal not in text


def test_tokens_are_listed_rotated_and_revoked_by_admins(
    client: TestClient,
    admin_headers: dict[str, str],
    therapist_headers: dict[str, str],
    rig: dict[str, Any],
    clock: FakeClock,
) -> None:
    old = rig["token"]
    assert client.get("/api/v1/rigs/tokens", headers=therapist_headers).status_code == 403
    rotate_url = f"/api/v1/rigs/{rig['id']}/token/rotate"
    revoke_url = f"/api/v1/rigs/{rig['id']}/token/revoke"
    assert client.post(rotate_url, headers=therapist_headers).status_code == 403
    assert client.post(revoke_url, headers=_bearer(old)).status_code == 401
    [listed] = client.get("/api/v1/rigs/tokens", headers=admin_headers).json()
    assert listed["rig_name"] == "rig-scope" and listed["active"] is True
    assert listed["last_used_at"] is None and listed["issued_at"] is not None
    assert "token" not in listed

    clock.advance(120)
    rotated = client.post(rotate_url, headers=admin_headers)
    assert rotated.status_code == 200, rotated.text
    new = rotated.json()["token"]
    assert new.startswith("rig_") and new != old
    assert rotated.json()["issued_at"].startswith(clock.now.strftime("%Y-%m-%dT%H:%M"))
    assert client.post("/api/v1/rig/heartbeat", json=BEAT, headers=_bearer(old)).status_code == 401
    assert client.post("/api/v1/rig/heartbeat", json=BEAT, headers=_bearer(new)).status_code == 200

    revoked = client.post(revoke_url, headers=admin_headers)
    assert revoked.status_code == 200 and revoked.json()["active"] is False
    assert revoked.json()["revoked_at"] is not None
    dead = client.post("/api/v1/rig/heartbeat", json=BEAT, headers=_bearer(new))
    assert dead.status_code == 401
    assert client.post(revoke_url, headers=admin_headers).status_code == 200  # idempotent
    # Rotating re-issues a working token.
    again = client.post(rotate_url, headers=admin_headers).json()
    assert again["active"] is True and again["revoked_at"] is None
    ok = client.post("/api/v1/rig/heartbeat", json=BEAT, headers=_bearer(again["token"]))
    assert ok.status_code == 200
    assert client.post("/api/v1/rigs/999999/token/rotate", headers=admin_headers).status_code == 404


def test_last_use_is_recorded_at_most_once_a_minute(
    client: TestClient, admin_headers: dict[str, str], rig: dict[str, Any], clock: FakeClock
) -> None:
    def last_used() -> str | None:
        [row] = client.get("/api/v1/rigs/tokens", headers=admin_headers).json()
        value: str | None = row["last_used_at"]
        return value

    first = clock.now
    assert client.post("/api/v1/rig/heartbeat", json=BEAT, headers=_bearer(rig["token"])).is_success
    assert last_used() is not None
    recorded = last_used()
    assert recorded is not None and recorded.startswith(first.strftime("%Y-%m-%dT%H:%M:%S"))
    clock.advance(59)
    client.post("/api/v1/rig/heartbeat", json=BEAT, headers=_bearer(rig["token"]))
    assert last_used() == recorded  # throttled: no write on every heartbeat
    clock.advance(2)
    client.post("/api/v1/rig/heartbeat", json=BEAT, headers=_bearer(rig["token"]))
    later = last_used()
    assert later is not None and later.startswith(clock.now.strftime("%Y-%m-%dT%H:%M:%S"))


def test_cli_lists_rotates_revokes_and_assigns(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from backend.auth.tokens import token_digest
    from backend.cli import main
    from backend.db.models import Subject
    from backend.db.repositories.sessions import RigRepository
    from backend.db.session import create_db_engine, make_session_factory
    from backend.settings import Settings

    url = f"sqlite:///{tmp_path / 'cli.db'}"
    monkeypatch.setenv("DUET_DATABASE_URL", url)
    assert main(["migrate"]) == 0
    assert main(["rig", "add", "rig-cli"]) == 0
    first = capsys.readouterr().out.split("DUET_RIG_TOKEN=")[1].strip()
    engine = create_db_engine(url)
    factory = make_session_factory(engine)
    secret = Settings().secret_key

    def live(token: str) -> bool:
        with factory() as session:
            return RigRepository(session).by_token_hash(token_digest(secret, token)) is not None

    try:
        with factory() as session, session.begin():
            session.add(Subject(code="CLI-1"))
        assert live(first)
        assert main(["rig", "list"]) == 0
        out = capsys.readouterr().out
        assert "rig-cli" in out and "active" in out and "last used never" in out

        assert main(["rig", "rotate", "rig-cli"]) == 0
        second = capsys.readouterr().out.split("DUET_RIG_TOKEN=")[1].strip()
        assert second != first and live(second) and not live(first)

        assert main(["rig", "revoke", "rig-cli"]) == 0
        assert "revoked" in capsys.readouterr().out
        assert not live(second)
        assert main(["rig", "list"]) == 0
        assert "revoked 20" in capsys.readouterr().out

        assert main(["rig", "assign", "rig-cli", "cli-1"]) == 0
        assert "subject CLI-1 assigned to rig rig-cli" in capsys.readouterr().out
        assert main(["rig", "list"]) == 0
        assert "1 subject(s) assigned" in capsys.readouterr().out
        assert main(["rig", "assign", "rig-cli", "CLI-1", "--remove"]) == 0
        assert "no longer assigned" in capsys.readouterr().out

        assert main(["rig", "rotate", "no-such-rig"]) == 2
        assert "no rig named no-such-rig" in capsys.readouterr().err
        assert main(["rig", "assign", "rig-cli", "NOPE"]) == 2
        assert "no subject with code NOPE" in capsys.readouterr().err

        # `make run`'s demo seed assigns its subject to its rig (its batch runs open
        # their sessions as the rig), idempotently.
        token_file = tmp_path / "sim-rig.token"
        for _ in range(2):
            assert main(["demo-seed", "--token-file", str(token_file)]) == 0
        with factory() as session:
            demo = RigRepository(session).by_name("sim-rig")
            assert demo is not None
            codes = [s.code for _, s in RigRepository(session).assigned_subjects(demo.id)]
            assert codes == ["DEMO-01"]
    finally:
        engine.dispose()
