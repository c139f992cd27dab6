from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from pydantic import ValidationError

from backend.auth.ticket_keys import ticket_signing_key
from backend.auth.tickets import generate_keypair, load_private_key
from backend.settings import DEFAULT_SECRET_KEY, Settings
from gateway.stream.tickets import load_public_key

ROOT = Path(__file__).resolve().parents[2]
#: 32 random characters: the shortest production DUET_SECRET_KEY accepted.
STRONG_SECRET = "Jq7v-Rk2pX9mWz4LbT0sYc8NfH3gDa6U"


def test_default_secret_refused_outside_development() -> None:
    with pytest.raises(ValidationError, match="DUET_SECRET_KEY"):
        Settings(env="production", secret_key=DEFAULT_SECRET_KEY)
    assert Settings(env="development").secret_key == DEFAULT_SECRET_KEY
    key = generate_keypair()[0]
    assert Settings(env="production", secret_key=STRONG_SECRET, ticket_private_key=key).env == (
        "production"
    )


def test_production_needs_a_readable_ed25519_ticket_key(tmp_path: Path) -> None:
    with pytest.raises(ValidationError, match="DUET_TICKET_PRIVATE_KEY_FILE"):
        Settings(env="production", secret_key=STRONG_SECRET)
    private, public = generate_keypair()
    with pytest.raises(ValidationError, match=r"DUET_TICKET_PRIVATE_KEY: .*private key"):
        Settings(env="production", secret_key=STRONG_SECRET, ticket_private_key=public)
    with pytest.raises(ValidationError, match="cannot read it"):
        Settings(
            env="production",
            secret_key=STRONG_SECRET,
            ticket_private_key_file=tmp_path / "missing.pem",
        )
    key_file = tmp_path / "ticket-private.pem"
    key_file.write_text(private)
    settings = Settings(
        env="production", secret_key=STRONG_SECRET, ticket_private_key_file=key_file
    )
    assert ticket_signing_key(settings).public_key() == load_public_key(public)


def test_development_generates_and_keeps_a_ticket_key_pair(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from backend.auth import ticket_keys

    monkeypatch.setattr(ticket_keys, "DEV_KEY_DIR", tmp_path / "keys")
    first = ticket_signing_key(Settings(env="development"))
    assert (tmp_path / "keys" / "ticket-private.pem").stat().st_mode & 0o077 == 0
    public = load_public_key((tmp_path / "keys" / "ticket-public.pem").read_text())
    assert first.public_key() == public
    assert ticket_signing_key(Settings(env="development")).public_key() == public  # kept


def test_cli_makes_a_ticket_key_pair(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from backend.cli import main

    assert main(["keys", "ticket-keypair", "--out", str(tmp_path / "k")]) == 0
    private = load_private_key((tmp_path / "k" / "ticket-private.pem").read_text())
    public = load_public_key((tmp_path / "k" / "ticket-public.pem").read_text())
    assert private.public_key() == public
    assert main(["keys", "ticket-keypair", "--out", str(tmp_path / "k")]) == 1  # no overwrite
    capsys.readouterr()
    assert main(["keys", "ticket-keypair"]) == 0
    lines = dict(
        line.split("=", 1)
        for line in capsys.readouterr().out.splitlines()
        if not line.startswith("#")
    )
    pair = load_private_key(lines["DUET_TICKET_PRIVATE_KEY"])
    assert pair.public_key() == load_public_key(lines["DUET_TICKET_PUBLIC_KEY"])


def test_database_url_must_name_a_supported_driver() -> None:
    with pytest.raises(ValidationError, match="database_url"):
        Settings(database_url="mysql://localhost/duet")
    assert Settings(database_url="postgresql://u@h/db").database_url.startswith(
        "postgresql+psycopg://"
    )


def _cli(*args: str, env: dict[str, str], stdin: str = "") -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "backend", *args],
        cwd=ROOT,
        env={**os.environ, **env},
        input=stdin,
        capture_output=True,
        text=True,
        timeout=60,
    )


def test_cli_migrate_and_user_add(tmp_path: Path) -> None:
    env = {
        "DUET_DATABASE_URL": f"sqlite:///{tmp_path / 'cli.db'}",
        "DUET_NEW_USER_PASSWORD": "a-long-password",
    }
    migrated = _cli("migrate", env=env)
    assert migrated.returncode == 0, migrated.stderr
    added = _cli("user", "add", "ther@clinic.test", "--role", "therapist", env=env)
    assert added.returncode == 0, added.stderr
    assert "created therapist ther@clinic.test" in added.stdout
    again = _cli("user", "add", "ther@clinic.test", "--role", "therapist", env=env)
    assert again.returncode == 2 and "already exists" in again.stderr
    bad_role = _cli("user", "add", "x@clinic.test", "--role", "wizard", env=env)
    assert bad_role.returncode == 2 and "--role" in bad_role.stderr


def test_cli_reports_bad_configuration_naming_the_variable(tmp_path: Path) -> None:
    result = _cli("migrate", env={"DUET_DATABASE_URL": "oracle://nope"})
    assert result.returncode == 2
    assert "DUET_DATABASE_URL" in result.stderr


def test_first_start_creates_admin_and_prints_generated_password_once(tmp_path: Path) -> None:
    from fastapi.testclient import TestClient

    from backend.app import create_app
    from backend.db.migrate import upgrade

    url = f"sqlite:///{tmp_path / 'boot.db'}"
    upgrade(url)
    settings = Settings(database_url=url, admin_email="boss@clinic.test")
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out), TestClient(create_app(settings)) as client:
        pass
    printed = out.getvalue()
    assert "boss@clinic.test" in printed
    password = printed.split("password: ")[1].split()[0]
    with TestClient(create_app(settings)) as client:
        ok = client.post(
            "/api/v1/auth/login", json={"email": "boss@clinic.test", "password": password}
        )
        assert ok.status_code == 200 and ok.json()["user"]["role"] == "admin"
    second = io.StringIO()
    with contextlib.redirect_stdout(second), TestClient(create_app(settings)):
        pass
    assert "password" not in second.getvalue()  # shown once, never again


def test_committed_openapi_schema_matches_the_app() -> None:
    """The front end's generated client is built from frontend/openapi.json: keep it current
    (`make openapi`)."""
    import json

    from backend.app import create_app

    live = create_app(Settings(database_url="sqlite://"), bootstrap_admin=False).openapi()
    committed = json.loads((ROOT / "frontend" / "openapi.json").read_text())
    assert committed == json.loads(json.dumps(live)), "run `make openapi` and commit the result"


def test_operation_ids_are_the_route_functions_names_and_unique() -> None:
    """The generated TypeScript client names each call after its operationId: short and
    unique (login, list_subjects), not FastAPI's default login_api_v1_auth_login_post."""
    from backend.api import auth
    from backend.app import create_app

    app = create_app(Settings(database_url="sqlite://"), bootstrap_admin=False)
    schema = app.openapi()
    operation_ids = [op["operationId"] for item in schema["paths"].values() for op in item.values()]
    assert len(operation_ids) == len(set(operation_ids))
    assert schema["paths"]["/api/v1/auth/login"]["post"]["operationId"] == auth.login.__name__
    assert not any("api_v1" in oid for oid in operation_ids)
