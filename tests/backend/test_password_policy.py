"""Password policy by strength (issue 14 item 6): a minimum length plus zxcvbn's estimate.

"aaaaaaaaaa" (long enough, trivially guessed) and a password equal to or containing
the account's email are refused with a sentence naming the field, wherever a
password is set: user create (API and CLI), change-password, CLI set-password and
DUET_ADMIN_PASSWORD at startup. The reset's generated password passes it.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from pydantic import ValidationError

from backend.auth.passwords import password_problem
from backend.settings import Settings
from tests.backend.conftest import PASSWORD, login, make_user
from tests.conftest import TEST_SECRET

ROOT = Path(__file__).resolve().parents[2]
STRONG = "lemon-harbor-77-violet"
EASY = "Password is too easy to guess: "


def test_the_estimator_refuses_repeats_common_words_and_the_email() -> None:
    problem = password_problem("aaaaaaaaaa")
    assert problem is not None and problem.startswith(EASY) and "Repeats" in problem
    assert password_problem("password123") is not None
    email = "pat.jones@clinic.test"
    assert password_problem(email, email=email) == (
        EASY + "it must not contain your email address."
    )
    assert password_problem(f"my {email.upper()} 2026", email=email) is not None
    assert password_problem("Patricia.Jones", email="patricia.jones@clinic.test") == (
        EASY + "it must not contain your email address."
    )
    assert password_problem("short") == "Password is too short: use at least 10 characters."
    assert password_problem(STRONG, email=email) is None
    assert password_problem(PASSWORD, email=email) is None


@pytest.mark.parametrize("weak", ["aaaaaaaaaa", "new.person@clinic.test"])
def test_creating_a_user_with_an_easy_password_is_refused_naming_the_field(
    client: TestClient, admin_headers: dict[str, str], weak: str
) -> None:
    body = {"email": "new.person@clinic.test", "password": weak, "role": "therapist"}
    r = client.post("/api/v1/users", json=body, headers=admin_headers)
    assert r.status_code == 422, r.text
    error = r.json()["error"]
    assert error["message"].startswith(EASY)
    assert error["fields"]["password"].startswith(EASY)
    ok = client.post("/api/v1/users", json={**body, "password": STRONG}, headers=admin_headers)
    assert ok.status_code == 201, ok.text


def test_change_password_applies_the_policy(
    client: TestClient, session_factory: object, therapist_headers: dict[str, str]
) -> None:
    url = "/api/v1/auth/change-password"
    for weak in ("aaaaaaaaaa", "therapist@clinic.test", "my-therapist@clinic.test-pw"):
        r = client.post(
            url,
            json={"current_password": PASSWORD, "new_password": weak},
            headers=therapist_headers,
        )
        assert r.status_code == 422, r.text
        assert r.json()["error"]["fields"]["new_password"].startswith(EASY)
    r = client.post(
        url, json={"current_password": PASSWORD, "new_password": STRONG}, headers=therapist_headers
    )
    assert r.status_code == 204, r.text


def test_a_reset_password_passes_the_policy(
    client: TestClient, admin_headers: dict[str, str], session_factory: object
) -> None:
    make_user(session_factory, "t@clinic.test", "therapist")  # type: ignore[arg-type]
    users = client.get("/api/v1/users", headers=admin_headers).json()
    uid = next(u["id"] for u in users if u["email"] == "t@clinic.test")
    for _ in range(5):
        r = client.post(f"/api/v1/users/{uid}/reset-password", headers=admin_headers)
        assert r.status_code == 200, r.text
        assert password_problem(r.json()["password"], email="t@clinic.test") is None
    login(client, "t@clinic.test", r.json()["password"])


def test_a_weak_admin_password_is_refused_in_the_settings() -> None:
    with pytest.raises(ValidationError) as caught:
        Settings(
            env="test",
            secret_key=TEST_SECRET,
            admin_email="boss@clinic.test",
            admin_password="aaaaaaaaaa",
        )
    (err,) = caught.value.errors()
    assert err["loc"] == ("admin_password",)
    assert err["msg"].startswith(EASY) and "Repeats" in err["msg"]
    with pytest.raises(ValidationError, match="must not contain your email"):
        Settings(
            env="test",
            secret_key=TEST_SECRET,
            admin_email="boss@clinic.test",
            admin_password="boss@clinic.test",
        )
    assert Settings(env="test", secret_key=TEST_SECRET, admin_password=STRONG).admin_password


def _cli(*args: str, env: dict[str, str], stdin: str = "") -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "backend", *args],
        cwd=ROOT,
        env={**os.environ, **env},
        input=stdin,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_serve_refuses_to_start_with_a_weak_admin_password(tmp_path: Path) -> None:
    env = {
        "DUET_DATABASE_URL": f"sqlite:///{tmp_path / 'serve.db'}",
        "DUET_RECORDINGS_DIR": str(tmp_path / "rec"),
        "DUET_ADMIN_EMAIL": "boss@clinic.test",
        "DUET_ADMIN_PASSWORD": "aaaaaaaaaa",
        "DUET_PORT": "1",  # never reached: the configuration is refused first
    }
    result = _cli("serve", env=env)
    assert result.returncode == 2, result.stdout + result.stderr
    assert "configuration error: DUET_ADMIN_PASSWORD: Password is too easy to guess" in (
        result.stderr
    )
    assert "Duet backend:" not in result.stdout


def test_cli_user_add_and_set_password_apply_the_policy(tmp_path: Path) -> None:
    env = {
        "DUET_DATABASE_URL": f"sqlite:///{tmp_path / 'cli.db'}",
        "DUET_RECORDINGS_DIR": str(tmp_path / "rec"),
    }
    assert _cli("migrate", env=env).returncode == 0
    weak = _cli(
        "user",
        "add",
        "t@clinic.test",
        "--role",
        "therapist",
        env={**env, "DUET_NEW_USER_PASSWORD": "aaaaaaaaaa"},
    )
    assert weak.returncode != 0
    assert EASY in weak.stderr
    added = _cli(
        "user",
        "add",
        "t@clinic.test",
        "--role",
        "therapist",
        env={**env, "DUET_NEW_USER_PASSWORD": STRONG},
    )
    assert added.returncode == 0, added.stderr
    refused = _cli(
        "user",
        "set-password",
        "t@clinic.test",
        "--password-stdin",
        env=env,
        stdin="t@clinic.test\n",
    )
    assert refused.returncode == 2
    assert "error: Password is too easy to guess: it must not contain your email" in (
        refused.stderr
    )
    done = _cli(
        "user",
        "set-password",
        "t@clinic.test",
        "--password-stdin",
        env=env,
        stdin="another-sturdy-phrase-42\n",
    )
    assert done.returncode == 0, done.stderr
