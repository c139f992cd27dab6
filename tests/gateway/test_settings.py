"""gateway/settings.py: browser origins allowed on the websocket, derived from the backend's URL."""

from __future__ import annotations

import pytest

from gateway.settings import GatewaySettings, default_allowed_origins


def settings(**env: str) -> GatewaySettings:
    return GatewaySettings(_env_file=None, **env)  # type: ignore[call-arg, arg-type]


@pytest.mark.parametrize(
    ("backend_url", "expected"),
    [
        (None, ["http://127.0.0.1:8000", "http://localhost:8000"]),
        ("http://127.0.0.1:9500", ["http://127.0.0.1:9500", "http://localhost:9500"]),
        ("http://localhost:9500/", ["http://127.0.0.1:9500", "http://localhost:9500"]),
        ("http://[::1]:9500", ["http://127.0.0.1:9500", "http://localhost:9500"]),
        ("https://duet.example.org", ["https://duet.example.org"]),
        ("https://Duet.Example.org:443/api", ["https://duet.example.org"]),
        ("http://10.0.0.5:8000", ["http://10.0.0.5:8000"]),
    ],
)
def test_derived_from_the_backend_url_plus_the_vite_dev_server(
    backend_url: str | None, expected: list[str]
) -> None:
    vite = ["http://127.0.0.1:5173", "http://localhost:5173"]
    assert list(default_allowed_origins(backend_url)) == expected + vite


def test_unset_follows_duet_backend_url(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("DUET_BACKEND_URL", "http://127.0.0.1:9500")
    monkeypatch.delenv("DUET_GATEWAY_ALLOWED_ORIGINS", raising=False)
    s = GatewaySettings(_env_file=None)  # type: ignore[call-arg]
    assert "http://127.0.0.1:9500" in s.allowed_origins
    assert "http://localhost:9500" in s.allowed_origins
    assert "http://127.0.0.1:8000" not in s.allowed_origins


def test_configured_origins_replace_the_derived_ones(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("DUET_BACKEND_URL", "http://127.0.0.1:9500")
    monkeypatch.setenv("DUET_GATEWAY_ALLOWED_ORIGINS", "https://a.example/, https://b.example")
    s = GatewaySettings(_env_file=None)  # type: ignore[call-arg]
    assert s.allowed_origins == ("https://a.example", "https://b.example")


def test_an_empty_list_means_unset_rather_than_refusing_every_browser() -> None:
    s = settings(gateway_allowed_origins=" , ", backend_url="http://127.0.0.1:9500")
    assert s.allowed_origins[0] == "http://127.0.0.1:9500"
