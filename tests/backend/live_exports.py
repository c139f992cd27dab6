"""Seed a subject with many recorded sessions on a live backend, and read HTTP by hand.

Shared by tests/backend/test_export_live.py and bench/bench_export_concurrency.py.
Records go in the way a rig sends them (POST /api/v1/rig/tasks over HTTP), so
ingest, metrics and the recording store are the real ones.
"""

from __future__ import annotations

import socket
import uuid
from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta

import h11
import httpx

from tests.backend.recordings import QUICK_TASK, make_task_body, upload_task
from training.schemas import TaskParameters

PASSWORD = "a-long-password"


@dataclass
class SeededSubject:
    subject_id: int
    session_ids: list[str]
    task_ids: list[str]
    staff_headers: dict[str, str]
    rig_headers: dict[str, str]
    rig_id: int
    #: the uploaded recordings (the bytes the store holds), when asked for
    bodies: list[bytes] = field(default_factory=list)


def seed_subject(
    base_url: str,
    database_url: str,
    *,
    n_sessions: int,
    tasks_per_session: int = 2,
    params: TaskParameters = QUICK_TASK,
    keep_bodies: bool = False,
) -> SeededSubject:
    """A therapist, a rig and a subject with ``n_sessions`` quick-demo sessions, each with
    ``tasks_per_session`` uploaded task recordings (quick-demo has 2 task slots)."""
    from backend.db.models import Subject
    from backend.db.session import create_db_engine, make_session_factory
    from backend.schemas.sessions import SessionCreate
    from backend.services.rigs import register_rig
    from backend.services.sessions import create_session
    from backend.services.users import create_user
    from tests.conftest import TEST_SECRET

    tag = uuid.uuid4().hex[:8]
    email = f"export-{tag}@clinic.test"
    engine = create_db_engine(database_url)
    try:
        with make_session_factory(engine)() as session, session.begin():
            user = create_user(session, email=email, password=PASSWORD, role="therapist")
            subject = Subject(
                code=f"EXP-{tag}",
                rom_left_min_deg=-10,
                rom_left_max_deg=100,
                rom_right_min_deg=-10,
                rom_right_max_deg=100,
            )
            session.add(subject)
            session.flush()
            rig, token = register_rig(session, TEST_SECRET, f"rig-{tag}", user.id)
            session_ids = [
                create_session(
                    session,
                    SessionCreate(subject_id=subject.id, rig_id=rig.id, protocol_name="quick-demo"),
                    user.id,
                ).id
                for _ in range(n_sessions)
            ]
            subject_id, rig_id = subject.id, rig.id
    finally:
        engine.dispose()
    rig_headers = {"Authorization": f"Bearer {token}"}
    seeded = SeededSubject(subject_id, session_ids, [], {}, rig_headers, rig_id)
    with httpx.Client(base_url=base_url, timeout=60) as client:
        login = client.post("/api/v1/auth/login", json={"email": email, "password": PASSWORD})
        login.raise_for_status()
        seeded.staff_headers = {"Authorization": f"Bearer {login.json()['access_token']}"}
        for s_index, session_id in enumerate(session_ids):
            for task_index in range(tasks_per_session):
                task_id, body = make_task_body(
                    session_id,
                    params=params,
                    task_index=task_index,
                    offset_deg=0.3 * task_index + 0.05 * s_index,
                    seed=s_index * 100 + task_index,
                    # a real server checks it against the session's lifetime (real clock)
                    started_at=(datetime.now(UTC) - timedelta(seconds=30 - task_index)).isoformat(),
                )
                response = upload_task(client, rig_headers, task_id, body)
                assert response.status_code == 200, response.text
                seeded.task_ids.append(task_id)
                if keep_bodies:
                    seeded.bodies.append(body)
    return seeded


class RawStream:
    """One HTTP/1.1 GET on a plain socket with a small receive buffer, read at the caller's pace.

    A client that stops reading makes the server's send block once the (small,
    known) socket buffers are full: the test can then prove the response is
    still mid-flight while it does other requests.
    """

    def __init__(self, base_url: str, path: str, headers: dict[str, str], rcvbuf: int) -> None:
        url = httpx.URL(base_url)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        # Before connect, so the window is advertised small from the start (no autotuning).
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
        self.sock.settimeout(60)
        self.sock.connect((url.host, url.port or 80))
        self.conn = h11.Connection(h11.CLIENT)
        request = h11.Request(
            method="GET",
            target=path,
            headers=[("Host", f"{url.host}:{url.port}"), *headers.items()],
        )
        self.sock.sendall(self.conn.send(request) + self.conn.send(h11.EndOfMessage()))
        self.status: int | None = None
        self.body = bytearray()
        self.done = False

    @property
    def rcvbuf(self) -> int:
        return int(self.sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF))

    def _next_event(self) -> object:
        while True:
            event = self.conn.next_event()
            if event is h11.NEED_DATA:
                self.conn.receive_data(self.sock.recv(65536))
                continue
            return event

    def read_until(self, n_bytes: int | None) -> None:
        """Read until at least ``n_bytes`` of body arrived (None: to the end)."""
        while not self.done and (n_bytes is None or len(self.body) < n_bytes):
            event = self._next_event()
            if isinstance(event, h11.Response):
                self.status = event.status_code
            elif isinstance(event, h11.Data):
                self.body += event.data
            elif isinstance(event, h11.EndOfMessage):
                self.done = True

    def close(self) -> None:
        self.sock.close()
