"""A real backend (uvicorn) on a loopback port, for gateway↔backend and browser tests."""

from __future__ import annotations

import socket
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tests.conftest import TEST_SECRET
from tests.support.waiting import eventually


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


@dataclass
class LiveBackend:
    url: str
    database_url: str
    server: Any
    thread: threading.Thread
    recordings_dir: Path

    def stop(self) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=10)


def start_backend(
    database_url: str,
    port: int | None = None,
    frontend_dist: Path | None = None,
    gateway_ws_url: str | None = None,
    recordings_dir: Path | None = None,
) -> LiveBackend:
    import uvicorn

    from backend.app import create_app
    from backend.settings import Settings

    kwargs: dict[str, Any] = {}
    if frontend_dist is not None:
        kwargs["frontend_dist"] = frontend_dist
    if gateway_ws_url is not None:
        kwargs["gateway_ws_url"] = gateway_ws_url
    # Recordings beside a throwaway SQLite file, or in a fresh temporary directory:
    # never in the developer's var/recordings.
    kwargs["recordings_dir"] = recordings_dir or _recordings_dir_for(database_url)
    settings = Settings(env="test", database_url=database_url, secret_key=TEST_SECRET, **kwargs)
    port = port or free_port()
    server = uvicorn.Server(
        uvicorn.Config(
            create_app(settings, bootstrap_admin=False),
            host="127.0.0.1",
            port=port,
            log_level="warning",
        )
    )
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()

    def started() -> bool:
        assert thread.is_alive(), "the backend's server thread exited"
        return bool(server.started)

    eventually(started, "the backend to start", timeout_s=60, interval_s=0.02)
    return LiveBackend(
        f"http://127.0.0.1:{port}", database_url, server, thread, settings.recordings_dir
    )


def _recordings_dir_for(database_url: str) -> Path:
    from sqlalchemy.engine import make_url

    url = make_url(database_url)
    if url.get_backend_name() == "sqlite" and url.database not in (None, "", ":memory:"):
        return Path(str(url.database)).parent / "recordings"
    return Path(tempfile.mkdtemp(prefix="duet-recordings-"))


def seed_rig_and_session(database_url: str, protocol_name: str = "quick-demo") -> tuple[str, str]:
    """Register a rig and schedule a session (quick-demo unless told); returns (rig token,
    session id)."""
    from backend.db.base import utcnow
    from backend.db.models import Subject
    from backend.db.session import create_db_engine, make_session_factory
    from backend.schemas.sessions import SessionCreate
    from backend.services.rigs import assign_subject, register_rig
    from backend.services.sessions import create_session
    from backend.services.users import create_user

    engine = create_db_engine(database_url)
    try:
        with make_session_factory(engine)() as session, session.begin():
            user = create_user(
                session, email="t@clinic.test", password="a-long-password", role="therapist"
            )
            subject = Subject(
                code="LIVE-1",
                rom_left_min_deg=-10,
                rom_left_max_deg=100,
                rom_right_min_deg=-10,
                rom_right_max_deg=100,
            )
            session.add(subject)
            session.flush()
            rig, token = register_rig(session, TEST_SECRET, "rig-live", user.id)
            # Batch runs open their own sessions: only for subjects assigned to the rig.
            assign_subject(session, rig, subject.id, user.id, utcnow())
            created = create_session(
                session,
                SessionCreate(subject_id=subject.id, rig_id=rig.id, protocol_name=protocol_name),
                user.id,
            )
            return token, created.id
    finally:
        engine.dispose()
