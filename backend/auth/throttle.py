"""Sign-in throttling by (account, address), with a ceiling per address.

Issue 14 item 1. What it replaces counted failures per account and per address
separately: five wrong passwords locked an account for its owner everywhere, and
five from one address (a clinic's TLS proxy, which every user shares) locked every
account. Now:

* **Per (account, address) pair**: after ``login_max_failures`` wrong passwords for
  one account from one address, that pair waits ``login_window_s`` seconds before its
  next attempt, and each further wrong password doubles the wait (capped at
  ``login_max_delay_s``). While it waits, attempts get 429 with Retry-After and the
  password is not checked. The owner signing in from another address is unaffected.
  A success resets the pair; a pair idle for a day is forgotten.
* **Per address**: ``login_address_max_failures`` wrong passwords on any accounts
  within ``login_address_window_s`` make the address wait until that window ends, so
  one address cannot try a few passwords on each of many accounts.
* **Atomic**: an attempt is counted before its password is checked, in one UPDATE
  (backend.db.repositories.login_attempts), and committed before the check; a success
  gives the place back. Concurrent wrong attempts therefore pass at most the limit's
  number of password checks (on PostgreSQL 40 concurrent ones passed 19 of 5 before).

The client's address is the connecting peer, unless that peer is one of
``DUET_TRUSTED_PROXIES``: then it is the right-most X-Forwarded-For address that is
not itself a trusted proxy. Uvicorn's own proxy-header handling is always off
(backend.cli serve passes proxy_headers=False): this module is the one place that
reads the header, so an untrusted client cannot choose its address by sending it.
"""

from __future__ import annotations

import ipaddress
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from datetime import datetime, timedelta

from sqlalchemy.orm import Session

from backend.db.repositories.login_attempts import ADDRESS_ROW, LoginAttemptRepository
from backend.errors import RateLimited
from backend.settings import IPNetwork, Settings

__all__ = ["Admission", "admit", "client_address", "retry_phrase", "settle"]

#: A pair with no attempt for this long starts again from zero.
PAIR_MEMORY = timedelta(days=1)


def _parse_ip(text: str) -> ipaddress.IPv4Address | ipaddress.IPv6Address | None:
    text = text.strip()
    if text.startswith("[") and "]" in text:  # "[2001:db8::1]:443"
        text = text[1 : text.index("]")]
    elif text.count(":") == 1:  # "203.0.113.7:51234"
        text = text.split(":", 1)[0]
    try:
        return ipaddress.ip_address(text)
    except ValueError:
        return None


def _trusted(
    address: ipaddress.IPv4Address | ipaddress.IPv6Address, networks: Sequence[IPNetwork]
) -> bool:
    return any(address in network for network in networks)


def client_address(
    peer: str | None, forwarded_for: Iterable[str], networks: Sequence[IPNetwork]
) -> str:
    """The client's address: ``peer`` unless it is a trusted proxy (see module doc).

    ``forwarded_for`` is every X-Forwarded-For header value, in order. Walking it from
    the right, trusted proxies are skipped and the first other address is the client;
    an entry that is not an address stops the walk at the last trusted hop (a proxy
    passed on garbage it was sent: believe no further).
    """
    if peer is None:
        return "unknown"
    peer_ip = _parse_ip(peer)
    if peer_ip is None or not networks or not _trusted(peer_ip, networks):
        return peer
    hops = [hop for value in forwarded_for for hop in value.split(",") if hop.strip()]
    current = peer_ip
    for hop in reversed(hops):
        hop_ip = _parse_ip(hop)
        if hop_ip is None:
            break
        current = hop_ip
        if not _trusted(hop_ip, networks):
            break
    return str(current)


def retry_phrase(seconds: int) -> str:
    if seconds < 120:
        return f"{seconds} second{'s' if seconds != 1 else ''}"
    return f"{math.ceil(seconds / 60)} minutes"


@dataclass(frozen=True)
class Admission:
    """An attempt let through to the password check (its counters already raised)."""

    email: str
    address: str


def _key(email: str) -> str:
    return email.strip().lower()[:254]


def admit(
    session: Session, settings: Settings, *, email: str, address: str, now: datetime
) -> Admission:
    """Count this attempt, or raise RateLimited (429, Retry-After) without counting it.

    Leaves the counts in the session's transaction: the caller commits before it
    checks the password, so concurrent attempts see them.
    """
    attempts = LoginAttemptRepository(session)
    key, address = _key(email), address[:64]
    address_window = timedelta(seconds=settings.login_address_window_s)

    def address_block(failures: int, first_at: datetime) -> datetime | None:
        if failures >= settings.login_address_max_failures:
            return first_at + address_window
        return None

    def pair_block(failures: int, _first_at: datetime) -> datetime | None:
        beyond = failures - settings.login_max_failures
        if beyond < 0:
            return None
        delay = min(settings.login_window_s * 2 ** min(beyond, 40), settings.login_max_delay_s)
        return now + timedelta(seconds=delay)

    until = attempts.admit(
        ADDRESS_ROW,
        address,
        now,
        restart_before=now - address_window,
        restart_on="first_at",
        block=address_block,
    )
    if until is not None:
        wait = _seconds(until, now)
        raise RateLimited(
            "Too many failed sign-in attempts from this network address; "
            f"try again in {retry_phrase(wait)}",
            headers={"Retry-After": str(wait)},
        )
    until = attempts.admit(
        key,
        address,
        now,
        restart_before=now - PAIR_MEMORY,
        restart_on="last_at",
        block=pair_block,
    )
    if until is not None:
        attempts.give_back(ADDRESS_ROW, address)  # not checked, so not a failure here
        wait = _seconds(until, now)
        raise RateLimited(
            "Too many wrong passwords for this account from this address; "
            f"try again in {retry_phrase(wait)}",
            headers={"Retry-After": str(wait)},
        )
    return Admission(email=key, address=address)


def settle(session: Session, admission: Admission, *, succeeded: bool, now: datetime) -> None:
    """After the check: a success resets its pair and gives back its address place.

    A failure needs nothing: it was counted by ``admit``.
    """
    if not succeeded:
        return
    attempts = LoginAttemptRepository(session)
    attempts.forget(admission.email, admission.address)
    attempts.give_back(ADDRESS_ROW, admission.address)
    attempts.prune(now - PAIR_MEMORY, now)


def _seconds(until: datetime, now: datetime) -> int:
    return max(1, math.ceil((until - now).total_seconds()))
