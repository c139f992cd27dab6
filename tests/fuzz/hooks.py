"""Schemathesis hooks for `make fuzz` (loaded through SCHEMATHESIS_HOOKS=tests.fuzz.hooks).

Every generated request goes out signed in: gateway routes (/api/v1/rig/...) with a rig
token, all others with an admin's Bearer token (no cookie, so the CSRF check does not
apply). The fuzzer is free to sign that admin out, reset its password, demote or
disable it, or retire the rig; before each case the credential is checked and, if the
fuzzer broke it, repaired in the database (a fresh session) or replaced (a new rig),
so the rest of the run still reaches the routes' own validation.
"""

from __future__ import annotations

import json
import os
import threading
from datetime import timedelta
from typing import Any

import httpx
import schemathesis
from sqlalchemy.orm import Session

from backend.api.deps import credential_is_live
from backend.auth.tokens import new_token, token_digest
from backend.db.base import utcnow
from backend.db.models import AuthSession, User
from backend.db.session import create_db_engine, make_session_factory

_STATE: dict[str, Any] = json.loads(os.environ["DUET_FUZZ_STATE"])
_factory = make_session_factory(create_db_engine(_STATE["database_url"]))
_lock = threading.Lock()
RIG_PATHS = r"^/api/v1/rig/"

# Task uploads are Parquet files: bytes (random bytes make a fine invalid one).
schemathesis.serializer.alias("application/vnd.apache.parquet", "application/octet-stream")


def _staff_token() -> str:
    """The admin's token; a new session (and the account restored) when the fuzzer ended it."""
    with _lock, _factory() as session, session.begin():
        token = str(_STATE["token"])
        user = session.get(User, _STATE["admin_id"])
        assert user is not None, "the fuzz admin was deleted"
        healthy = user.is_active and user.role == "admin" and not user.must_change_password
        if healthy and credential_is_live(session, _STATE["secret_key"], utcnow(), token):
            return token
        user.is_active, user.role, user.must_change_password = True, "admin", False
        _STATE["token"] = token = _mint_session(session, user.id)
        return token


def _mint_session(session: Session, user_id: int) -> str:
    token = new_token()
    now = utcnow()
    session.add(
        AuthSession(
            user_id=user_id,
            token_hash=token_digest(_STATE["secret_key"], token),
            created_at=now,
            expires_at=now + timedelta(hours=12),
        )
    )
    return token


def _rig_token() -> str:
    """The rig's token; a newly registered rig when the fuzzer retired or rotated it."""
    with _lock:
        token = str(_STATE["rig_token"])
        with _factory() as session:
            if credential_is_live(session, _STATE["secret_key"], utcnow(), token):
                return token
        _STATE["rigs"] = int(_STATE.get("rigs", 1)) + 1
    response = httpx.post(
        f"{_STATE['base_url']}/api/v1/rigs",
        json={"name": f"fuzz-rig-{_STATE['rigs']}"},
        headers={"Authorization": f"Bearer {_staff_token()}"},
    )
    response.raise_for_status()
    with _lock:
        _STATE["rig_token"] = token = response.json()["token"]
    return token


def _bearer(case: Any, token: str) -> None:
    case.headers = {
        **{k: v for k, v in (case.headers or {}).items() if k.lower() != "authorization"},
        "Authorization": f"Bearer {token}",
    }


@schemathesis.auth(refresh_interval=None).apply_to(path_regex=RIG_PATHS)
class RigToken:
    def get(self, case: Any, ctx: Any) -> str:
        return _rig_token()

    def set(self, case: Any, data: str, ctx: Any) -> None:
        _bearer(case, data)


@schemathesis.auth(refresh_interval=None).skip_for(path_regex=RIG_PATHS)
class StaffToken:
    def get(self, case: Any, ctx: Any) -> str:
        return _staff_token()

    def set(self, case: Any, data: str, ctx: Any) -> None:
        _bearer(case, data)
