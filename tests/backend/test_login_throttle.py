"""Sign-in throttling by (account, address) with a per-address ceiling (issue 14 item 1).

Before: five wrong passwords locked an account for its owner from anywhere, five from
one address (a clinic's TLS proxy) locked every account, X-Forwarded-For could not be
used behind a proxy, and on PostgreSQL 40 concurrent wrong logins passed 19 password
checks against a limit of 5. Time moves with the injected clock; nothing sleeps.
"""

from __future__ import annotations

import ipaddress
import socket
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import httpx
import pytest
import uvicorn
from fastapi.testclient import TestClient
from sqlalchemy.orm import Session, sessionmaker

import backend.services.users as user_service
from backend.app import create_app
from backend.auth.throttle import client_address
from backend.db.migrate import upgrade
from backend.services.users import create_user
from backend.settings import Settings
from tests.backend.conftest import PASSWORD, make_user
from tests.conftest import (
    TEST_SECRET,
    FakeClock,
    create_postgres_database,
    drop_postgres_database,
    require,
)

LOGIN = "/api/v1/auth/login"
OWNER = "owner@clinic.test"
ATTACKER_IP = "203.0.113.9"
OWNER_IP = "198.51.100.4"


@pytest.fixture
def checks(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Every password verification the login service performs."""
    seen: list[str] = []
    lock = threading.Lock()
    real = user_service.verify_password

    def counting(password_hash: str, password: str) -> bool:
        with lock:
            seen.append(password)
        return real(password_hash, password)

    monkeypatch.setattr(user_service, "verify_password", counting)
    return seen


def client_from(app: Any, host: str) -> TestClient:
    return TestClient(app, client=(host, 40000))


def attempt(
    client: TestClient, password: str, email: str = OWNER, headers: dict[str, str] | None = None
) -> httpx.Response:
    response = client.post(LOGIN, json={"email": email, "password": password}, headers=headers)
    client.cookies.clear()  # each attempt as a script makes it, without a session cookie
    return response


def test_owner_from_another_address_signs_in_after_an_attackers_20_failures(
    client: TestClient, app: Any, session_factory: sessionmaker[Session]
) -> None:
    make_user(session_factory, OWNER, "therapist")
    attacker = client_from(app, ATTACKER_IP)
    statuses = [attempt(attacker, f"guess-{i}").status_code for i in range(20)]
    assert statuses[:5] == [401] * 5
    assert set(statuses[5:]) == {429}
    owner = client_from(app, OWNER_IP)
    assert attempt(owner, PASSWORD).status_code == 200


def test_the_attackers_pair_waits_longer_after_each_failure_without_a_check(
    client: TestClient,
    app: Any,
    session_factory: sessionmaker[Session],
    clock: FakeClock,
    checks: list[str],
) -> None:
    make_user(session_factory, OWNER, "therapist")
    attacker = client_from(app, ATTACKER_IP)
    for i in range(5):
        assert attempt(attacker, f"guess-{i}").status_code == 401
    assert len(checks) == 5
    waits = []
    for _ in range(6):
        refused = attempt(attacker, "still-guessing")
        assert refused.status_code == 429
        assert refused.json()["error"]["code"] == "rate_limited"
        assert "this account from this address" in refused.json()["error"]["message"]
        # Even the right password is not checked while the pair waits.
        assert attempt(attacker, PASSWORD).status_code == 429
        wait = int(refused.headers["retry-after"])
        waits.append(wait)
        clock.advance(wait - 1)
        assert attempt(attacker, "too-early").status_code == 429
        clock.advance(1)
        assert attempt(attacker, "one-more-guess").status_code == 401
    assert waits == [60, 120, 240, 480, 900, 900]  # doubling, capped (DUET_LOGIN_MAX_DELAY_S)
    assert len(checks) == 5 + 6, "no password was checked while the pair had to wait"
    # The owner from the same address, once the wait is over, signs in and resets it.
    clock.advance(900)
    assert attempt(attacker, PASSWORD).status_code == 200
    assert attempt(attacker, "typo").status_code == 401


def test_failures_on_many_accounts_from_one_address_meet_a_ceiling(
    settings: Settings, db_engine: Any, session_factory: sessionmaker[Session], clock: FakeClock
) -> None:
    settings = settings.model_copy(update={"login_address_max_failures": 12})
    app = create_app(
        settings,
        engine=db_engine,
        session_factory=session_factory,
        clock=clock,
        bootstrap_admin=False,
    )
    make_user(session_factory, OWNER, "therapist")
    shared = client_from(app, ATTACKER_IP)
    # Five failures on five accounts no longer lock everyone behind that address.
    for i in range(5):
        assert attempt(shared, "bad", email=f"u{i}@clinic.test").status_code == 401
    assert attempt(shared, PASSWORD).status_code == 200  # a success does not count
    for i in range(5, 12):
        assert attempt(shared, "bad", email=f"u{i}@clinic.test").status_code == 401
    refused = attempt(shared, "bad", email="u99@clinic.test")
    assert refused.status_code == 429
    assert "from this network address" in refused.json()["error"]["message"]
    assert int(refused.headers["retry-after"]) == 600
    assert attempt(shared, PASSWORD).status_code == 429
    # Another address is not affected; this one is let in again when the window ends.
    assert attempt(client_from(app, OWNER_IP), PASSWORD).status_code == 200
    clock.advance(600)
    assert attempt(shared, PASSWORD).status_code == 200


def test_the_default_ceiling_is_generous(settings: Settings) -> None:
    assert settings.login_address_max_failures == 100
    assert settings.login_address_window_s == 600


def test_x_forwarded_for_from_an_untrusted_peer_is_ignored(
    client: TestClient, app: Any, session_factory: sessionmaker[Session]
) -> None:
    make_user(session_factory, OWNER, "therapist")
    attacker = client_from(app, ATTACKER_IP)
    # A new forged address each time does not buy new attempts.
    for i in range(5):
        forged = {"X-Forwarded-For": f"192.0.2.{i + 1}"}
        assert attempt(attacker, "bad", headers=forged).status_code == 401
    assert attempt(attacker, "bad", headers={"X-Forwarded-For": "192.0.2.77"}).status_code == 429
    # Nor can it pose as the owner's address to lock the owner out.
    owner = client_from(app, OWNER_IP)
    assert attempt(owner, PASSWORD).status_code == 200


def test_x_forwarded_for_from_a_trusted_proxy_names_the_client(
    settings: Settings, db_engine: Any, session_factory: sessionmaker[Session], clock: FakeClock
) -> None:
    settings = settings.model_copy(update={"trusted_proxies": "10.0.0.0/24, 192.168.7.1"})
    app = create_app(
        settings,
        engine=db_engine,
        session_factory=session_factory,
        clock=clock,
        bootstrap_admin=False,
    )
    make_user(session_factory, OWNER, "therapist")
    proxy = client_from(app, "10.0.0.2")  # every user arrives through the TLS proxy
    via_attacker = {"X-Forwarded-For": f"198.51.100.200, {ATTACKER_IP}"}  # first hop forged
    for _ in range(5):
        assert attempt(proxy, "bad", headers=via_attacker).status_code == 401
    assert attempt(proxy, PASSWORD, headers=via_attacker).status_code == 429
    # The owner, through the same proxy, is someone else.
    assert attempt(proxy, PASSWORD, headers={"X-Forwarded-For": OWNER_IP}).status_code == 200


def test_client_address_takes_the_right_most_untrusted_hop() -> None:
    nets = (ipaddress.ip_network("10.0.0.0/24"), ipaddress.ip_network("192.168.7.1/32"))
    assert client_address("10.0.0.2", ["1.2.3.4, 203.0.113.9, 192.168.7.1"], nets) == "203.0.113.9"
    assert client_address("10.0.0.2", ["1.2.3.4", "203.0.113.9"], nets) == "203.0.113.9"
    assert client_address("10.0.0.2", [], nets) == "10.0.0.2"
    assert client_address("10.0.0.2", ["nonsense, 192.168.7.1"], nets) == "192.168.7.1"
    assert client_address("198.51.100.4", ["203.0.113.9"], nets) == "198.51.100.4"
    assert client_address("10.0.0.2", ["203.0.113.9"], ()) == "10.0.0.2"
    assert client_address(None, ["203.0.113.9"], nets) == "unknown"


def test_trusted_proxies_setting_is_checked() -> None:
    with pytest.raises(ValueError, match="DUET_TRUSTED_PROXIES"):
        Settings(env="test", secret_key=TEST_SECRET, trusted_proxies="10.0.0.0/24, proxy.lan")
    assert Settings(env="test", secret_key=TEST_SECRET).trusted_proxy_networks == ()


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


@pytest.fixture
def live_server(tmp_path: Path, postgres_available: str | None) -> Iterator[Callable[[], str]]:
    """A real uvicorn server on its own fresh PostgreSQL database (committed data)."""
    require(postgres_available is None, postgres_available or "")
    url = create_postgres_database("duet_throttle")
    server: uvicorn.Server | None = None
    thread: threading.Thread | None = None
    try:
        upgrade(url)
        settings = Settings(
            env="test",
            database_url=url,
            secret_key=TEST_SECRET,
            recordings_dir=tmp_path / "recordings",
            session_sweep_period_s=1e9,
        )
        app = create_app(settings, bootstrap_admin=False)
        with app.state.session_factory() as session, session.begin():
            create_user(session, email=OWNER, password=PASSWORD, role="therapist")
        port = _free_port()
        server = uvicorn.Server(
            uvicorn.Config(
                app, host="127.0.0.1", port=port, log_level="warning", proxy_headers=False
            )
        )
        thread = threading.Thread(target=server.run, daemon=True)
        thread.start()
        base = f"http://127.0.0.1:{port}"

        def ready() -> str:
            for _ in range(600):
                if server is not None and server.started:
                    return base
                threading.Event().wait(0.05)
            raise AssertionError("the server did not start")

        yield ready
    finally:
        if server is not None:
            server.should_exit = True
        if thread is not None:
            thread.join(timeout=30)
        drop_postgres_database(url)


def test_concurrent_wrong_logins_on_postgresql_pass_at_most_the_limit_of_checks(
    live_server: Callable[[], str], checks: list[str]
) -> None:
    base = live_server()
    start = threading.Barrier(40)

    def one(i: int) -> int:
        with httpx.Client(base_url=base, timeout=120) as http:
            start.wait()
            return http.post(LOGIN, json={"email": OWNER, "password": f"wrong-{i}"}).status_code

    with ThreadPoolExecutor(max_workers=40) as pool:
        statuses = list(pool.map(one, range(40)))
    assert len(checks) <= 5, f"{len(checks)} password checks for a limit of 5"
    assert statuses.count(401) == len(checks)
    assert statuses.count(429) == 40 - len(checks)
    assert len(checks) == 5  # the limit is reached, not undershot
