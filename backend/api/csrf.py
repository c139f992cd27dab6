"""Cross-site request forgery: which site a state-changing request came from.

The session cookie (SameSite=Strict) is still sent by a browser on a form POST
from another origin of the same site (another port on the same host, a sibling
subdomain), so a page there could archive a subject with the staff member's
cookie. Browsers state where such a request comes from in ``Origin`` (Chromium
sends it on every POST, same-origin fetches included), or failing that in
``Referer``; neither can be set by the page. So a state-changing request
(POST, PUT, PATCH, DELETE) is accepted:

* with a Bearer token (a script or the gateway's rig token: no browser attaches
  one to a cross-site request by itself) whatever its Origin;
* with the session cookie only when its Origin (else its Referer) is the
  backend's own origin (the Host header with the request's scheme) or one of the
  configured ``allowed_origins`` (a TLS proxy in front: ``https://duet.clinic``);
* with neither credential (the login POST, for one) when it names no origin at
  all (a script) or an accepted one: a login from another site's page would sign
  the browser in as someone else (login CSRF).

``RequestGuard`` asks :func:`refusal` first, before any route body is read.
"""

from __future__ import annotations

from collections.abc import Iterable
from urllib.parse import urlsplit

from starlette.requests import cookie_parser
from starlette.types import Scope

__all__ = ["STATE_CHANGING_METHODS", "normalize_origin", "refusal"]

STATE_CHANGING_METHODS = frozenset({"POST", "PUT", "PATCH", "DELETE"})

_DEFAULT_PORTS = {"http": 80, "https": 443, "ws": 80, "wss": 443}

_OWN_PAGES = "Duet accepts changes only from its own pages"


def normalize_origin(value: str) -> str | None:
    """``scheme://host[:port]`` in lower case, default port dropped; None if not a URL."""
    try:
        parts = urlsplit(value.strip())
        port = parts.port
    except ValueError:
        return None
    scheme = parts.scheme.lower()
    host = (parts.hostname or "").lower()
    if not scheme or not host:
        return None
    if ":" in host:  # IPv6 literal
        host = f"[{host}]"
    if port is None or port == _DEFAULT_PORTS.get(scheme):
        return f"{scheme}://{host}"
    return f"{scheme}://{host}:{port}"


def refusal(scope: Scope, session_cookie: str, allowed_origins: Iterable[str]) -> str | None:
    """Why this request must be refused as cross-site, or None when it may go on."""
    if scope["method"] not in STATE_CHANGING_METHODS:
        return None
    headers = _headers(scope)
    authorization = headers.get("authorization", "")
    scheme, _, token = authorization.partition(" ")
    if scheme.lower() == "bearer" and token.strip():
        return None  # as deps.request_token: the Bearer token is the credential, not the cookie
    cookie = headers.get("cookie")
    has_cookie = bool(cookie and cookie_parser(cookie).get(session_cookie))

    origin_header = headers.get("origin")
    if origin_header is not None:
        claimed, label = origin_header.strip(), "Origin"
    elif headers.get("referer"):
        claimed, label = headers["referer"].strip(), "Referer"
    else:
        if not has_cookie:
            return None  # a script's login or an anonymous call: nothing to forge
        return (
            "This request did not say which site it came from (no Origin or Referer "
            f"header), so it was refused: with the sign-in cookie, {_OWN_PAGES}"
        )
    source = normalize_origin(claimed)
    if source is not None and source in _accepted(scope, headers, allowed_origins):
        return None
    shown = source or claimed[:100]
    return f"This request came from another site ({label} {shown}); {_OWN_PAGES}"


def _accepted(scope: Scope, headers: dict[str, str], allowed: Iterable[str]) -> set[str]:
    accepted = {o for o in (normalize_origin(a) for a in allowed) if o is not None}
    host = headers.get("host")
    if host:
        own = normalize_origin(f"{scope.get('scheme', 'http')}://{host}")
        if own is not None:
            accepted.add(own)
    return accepted


def _headers(scope: Scope) -> dict[str, str]:
    # First occurrence wins, as starlette's Headers.get does.
    found: dict[str, str] = {}
    for key, value in scope.get("headers", ()):
        found.setdefault(key.decode("latin-1").lower(), value.decode("latin-1"))
    return found
