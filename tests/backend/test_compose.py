"""docker-compose.yml against the settings classes (Docker itself does not run on these machines).

For each service that runs ``python -m backend`` or ``python -m gateway``:
every ``DUET_*`` variable it is given is a real field of that process's
settings class (both classes ignore unknown variables, so a typo would pass
silently), every required setting is provided, and the environment as
compose would interpolate it validates and lets the process start (the
backend's production rules, the gateway's :meth:`serve_problem`). Values an
operator must supply (``${VAR:?…}``) get a sample value; defaults
(``${VAR:-…}``) are used as written, so a default that fails validation is
caught too.
"""

from __future__ import annotations

import os
import re
import urllib.parse
from pathlib import Path
from typing import Any

import pytest
import yaml
from pydantic import BaseModel, ValidationError

from backend.auth.ticket_keys import ticket_signing_key
from backend.auth.tickets import generate_keypair, issue_ticket
from backend.settings import Settings
from contracts.tickets import one_line
from gateway.settings import GatewaySettings
from gateway.stream.tickets import load_public_key, verify_ticket

ROOT = Path(__file__).resolve().parents[2]
COMPOSE = ROOT / "docker-compose.yml"

_PRIVATE, _PUBLIC = generate_keypair()
#: What an operator would put in .env for the variables compose insists on (the key
#: pair as `python -m backend keys ticket-keypair` prints it).
OPERATOR_ENV = {
    "POSTGRES_PASSWORD": "a-database-password",
    # A key as the README says to generate one (the production rule refuses "k" * 48).
    "DUET_SECRET_KEY": "p8Zq3vN1xR7tLw0cJ5yH2mK9sD4fG6bE-aU_oT8iQ1nVzX3rY7cW",
    "DUET_TICKET_PRIVATE_KEY": one_line(_PRIVATE),
    "DUET_TICKET_PUBLIC_KEY": one_line(_PUBLIC),
}

_VAR = re.compile(
    r"\$(?:\$|\{(?P<name>[A-Za-z_][A-Za-z0-9_]*)(?:(?P<op>:?[-?])(?P<arg>[^}]*))?\}"
    r"|(?P<bare>[A-Za-z_][A-Za-z0-9_]*))"
)


class MissingVariable(Exception):
    pass


def interpolate(text: str, env: dict[str, str]) -> str:
    """Compose's variable substitution: $$, ${V}, $V, ${V:-d}, ${V-d}, ${V:?e}, ${V?e}."""

    def sub(m: re.Match[str]) -> str:
        if m.group(0) == "$$":
            return "$"
        name = m.group("name") or m.group("bare")
        op, arg = m.group("op"), m.group("arg") or ""
        value = env.get(name)
        unset = value is None or (op is not None and op.startswith(":") and value == "")
        if op in (":-", "-"):
            return arg if unset else str(value)
        if op in (":?", "?"):
            if unset:
                raise MissingVariable(f"{name}: {arg}")
            return str(value)
        return value or ""

    return _VAR.sub(sub, text)


def load_compose() -> dict[str, Any]:
    data = yaml.safe_load(COMPOSE.read_text())
    assert isinstance(data, dict) and isinstance(data.get("services"), dict)
    return data


def environment(service: dict[str, Any], env: dict[str, str]) -> dict[str, str]:
    raw = service.get("environment") or {}
    if isinstance(raw, list):  # ["KEY=value", ...]
        raw = dict(item.split("=", 1) if "=" in item else (item, "") for item in raw)
    return {str(k): interpolate(str(v), env) for k, v in raw.items()}


def duet_services() -> dict[str, type[BaseModel]]:
    """Service name → the settings class its command reads."""
    found: dict[str, type[BaseModel]] = {}
    for name, svc in load_compose()["services"].items():
        command = svc.get("command") or []
        if isinstance(command, str):
            command = command.split()
        if command[:3] == ["python", "-m", "backend"]:
            found[name] = Settings
        elif command[:3] == ["python", "-m", "gateway"]:
            found[name] = GatewaySettings
    return found


def instantiate(cls: type[BaseModel], env: dict[str, str], monkeypatch: pytest.MonkeyPatch) -> Any:
    """The settings the process would build from exactly this environment."""
    for key in list(os.environ):
        if key.startswith("DUET_"):
            monkeypatch.delenv(key)
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    return cls(_env_file=None)  # type: ignore[call-arg]


def test_both_processes_are_in_the_deployment() -> None:
    kinds = set(duet_services().values())
    assert kinds == {Settings, GatewaySettings}


def test_operator_values_are_the_ones_compose_requires() -> None:
    # Every ${VAR:?…} has a sample above (and no sample is for a variable compose never asks for).
    text = COMPOSE.read_text()
    required = {m.group("name") for m in _VAR.finditer(text) if (m.group("op") or "").endswith("?")}
    assert required == set(OPERATOR_ENV)


@pytest.mark.parametrize("service", sorted(duet_services()))
def test_every_duet_variable_is_a_real_setting(service: str) -> None:
    cls = duet_services()[service]
    env = environment(load_compose()["services"][service], OPERATOR_ENV)
    prefix = str(cls.model_config.get("env_prefix", ""))
    unknown = sorted(
        key
        for key in env
        if key.startswith(prefix) and key.removeprefix(prefix).lower() not in cls.model_fields
    )
    assert not unknown, f"{service}: {unknown} are not fields of {cls.__name__} (ignored silently)"


@pytest.mark.parametrize("service", sorted(duet_services()))
def test_required_settings_are_given_and_the_values_validate(
    service: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    cls = duet_services()[service]
    env = environment(load_compose()["services"][service], OPERATOR_ENV)
    prefix = str(cls.model_config.get("env_prefix", ""))
    missing = [
        name
        for name, f in cls.model_fields.items()
        if f.is_required() and prefix + name.upper() not in env
    ]
    assert not missing, f"{service}: required settings not given: {missing}"
    try:
        settings = instantiate(cls, env, monkeypatch)
    except ValidationError as exc:  # pragma: no cover - the failure message is the point
        pytest.fail(f"{service}: its environment does not validate:\n{exc}")
    assert settings.env == "production"
    if isinstance(settings, GatewaySettings):
        assert settings.serve_problem() is None
        assert settings.uploads_enabled or settings.rig_token is None


def test_without_the_operator_values_compose_refuses_to_start() -> None:
    # Secrets and keys are never defaulted: compose stops with the message instead.
    services = load_compose()["services"]
    for service in duet_services():
        with pytest.raises(MissingVariable, match=r"DUET_SECRET_KEY|DUET_TICKET_"):
            environment(services[service], {})


def test_gateway_verifies_the_backends_tickets_and_the_browser_can_reach_the_gateway(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    services = load_compose()["services"]
    kinds = duet_services()
    (backend_name,) = [n for n, c in kinds.items() if c is Settings]
    (gateway_name,) = [n for n, c in kinds.items() if c is GatewaySettings]
    backend = instantiate(Settings, environment(services[backend_name], OPERATOR_ENV), monkeypatch)
    gateway = instantiate(
        GatewaySettings, environment(services[gateway_name], OPERATOR_ENV), monkeypatch
    )
    # The backend signs tickets with the private key; the gateway holds only the public
    # half (and no DUET_SECRET_KEY at all), and both agree on the gateway's URL (aud).
    assert "DUET_SECRET_KEY" not in environment(services[gateway_name], OPERATOR_ENV)
    ticket = issue_ticket(ticket_signing_key(backend), "1", audience=backend.gateway_ws_url)
    verify_ticket(
        load_public_key(gateway.ticket_key_pem()), ticket, audience=gateway.gateway_ws_url
    )

    def published(service: dict[str, Any], container_port: int) -> tuple[str, int]:
        for mapping in service.get("ports", []):
            parts = str(mapping).split(":")
            if int(parts[-1]) == container_port:
                host = parts[0] if len(parts) == 3 else "0.0.0.0"
                return ("127.0.0.1" if host in ("0.0.0.0", "") else host), int(parts[-2])
        raise AssertionError(f"port {container_port} is not published")

    # The page's origin (the backend as published) may open the gateway's websocket…
    host, port = published(services[backend_name], 8000)
    assert f"http://{host}:{port}" in gateway.allowed_origins
    # …and the URL the backend hands browsers is where the gateway is published.
    ws = urllib.parse.urlsplit(backend.gateway_ws_url)
    gw_command = services[gateway_name]["command"]
    ws_port = int(gw_command[gw_command.index("--ws-port") + 1])
    assert (ws.hostname, ws.port) == published(services[gateway_name], ws_port)
    # The gateway uploads to the backend's service name and container port.
    assert gateway.backend_url == f"http://{backend_name}:8000"


def test_the_interpolation_helper_follows_compose() -> None:
    env = {"A": "1", "E": ""}
    assert interpolate("$$A ${A} $A ${B:-x} ${E:-y} ${E-z}", env) == "$A 1 1 x y "
    with pytest.raises(MissingVariable):
        interpolate("${E:?needed}", env)
    assert interpolate("${E?needed}", env) == ""


def test_every_service_comes_back_after_a_crash_or_reboot() -> None:
    services = load_compose()["services"]
    assert {name: svc.get("restart") for name, svc in services.items()} == {
        name: "unless-stopped" for name in services
    }
