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
        user.subject_id = None  # a subject-role link would not pass ck_users_subject_link_role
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


# ------------------------------------------------------------------ valid data
# Rules the OpenAPI schema states in words because JSON Schema cannot (it compares no
# two fields and knows neither today's date nor the rig's configured limits): see the
# descriptions of SubjectCreate, SubjectUpdate and AssessmentCreate. A case the fuzzer
# generates as *valid* must follow them too, or positive_data_acceptance would count
# the server's 422 for it as a rejected valid request. Negative cases are untouched.
RIG_LIMITS_DEG = (-30.0, 150.0)  # the fuzz server runs with the default DUET_RIG_POSITION_*


def _rom_ok(body: dict[str, Any], *, pairs: bool, limits: bool) -> bool:
    for side in ("left", "right"):
        low, high = body.get(f"rom_{side}_min_deg"), body.get(f"rom_{side}_max_deg")
        if pairs and (low is None) != (high is None):
            return False
        for value in (low, high):
            if limits and value is not None and not RIG_LIMITS_DEG[0] <= value <= RIG_LIMITS_DEG[1]:
                return False
        if low is not None and high is not None and low >= high:
            return False
    return True


def _assessment_ok(body: dict[str, Any], query: dict[str, Any]) -> bool:
    apply_rom = str(query.get("apply_rom", "false")).lower() == "true"
    rom = [body.get(f"rom_{s}_{e}_deg") for s in ("left", "right") for e in ("min", "max")]
    if apply_rom and all(v is None for v in rom):
        return False
    if not _rom_ok(body, pairs=True, limits=apply_rom):
        return False
    if str(body.get("assessed_on", "")) > utcnow().date().isoformat():
        return False
    items, total = body.get("fma_items"), body.get("fma_total")
    if isinstance(items, dict):
        # Items left unscored are null (partial entry, issue 16): they add nothing.
        score = sum(v for v in items.values() if isinstance(v, int))
        if (total is not None and score != total) or score > 66:
            return False
    seen = set()
    for score in body.get("ashworth") or []:
        key = (str(score.get("muscle_group", "")).strip().lower(), score.get("side"))
        if key in seen:
            return False
        seen.add(key)
    return True


@schemathesis.hook
def filter_case(context: Any, case: Any) -> bool:
    meta = getattr(case, "meta", None)
    if meta is None or not meta.generation.mode.is_positive or not isinstance(case.body, dict):
        return True
    body, path, method = case.body, case.operation.path, case.method.upper()
    if path == "/api/v1/subjects" or path == "/api/v1/subjects/{subject_id}":
        year = body.get("year_of_birth")
        if isinstance(year, int) and year > utcnow().year:
            return False
        # A PATCH is checked against the stored record: give a side whole or not at all.
        return _rom_ok(body, pairs=method == "PATCH", limits=True)
    if path == "/api/v1/subjects/{subject_id}/assessments" and method == "POST":
        return _assessment_ok(body, case.query or {})
    return True
