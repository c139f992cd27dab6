"""Lazy half of the heartbeat sweep: reads of sessions never show a dead 'running'.

The lifespan's periodic task (``backend.app``) sweeps every
``session_sweep_period_s``; between two sweeps a request that reads sessions
runs :func:`sweep_now` first, so it sees the same answer the next sweep would
give. The check is a read-only query; only when something is overdue does it
open its own short write transaction, committed before the request's own
(read-only) session starts, so the request's reads never hold the write lock.
"""

from __future__ import annotations

from collections.abc import Callable
from datetime import datetime, timedelta

from fastapi import Depends, Request
from sqlalchemy.orm import Session, sessionmaker

from backend.db.repositories.liveness import LivenessRepository
from backend.db.session import read_only_session
from backend.services.liveness import ACTIVE_STATUSES, interrupt_stale_sessions

__all__ = ["FreshSessions", "sweep_now"]


def sweep_now(factory: sessionmaker[Session], now: datetime, timeout_s: float) -> int:
    """Interrupt sessions on silent rigs in a transaction of its own; returns how many."""
    cutoff = now - timedelta(seconds=timeout_s)
    # The probe only reads: a read-only session, so it takes no write lock on SQLite
    # (every session read runs it; it must not queue behind an upload).
    with read_only_session(factory) as probe:
        if not LivenessRepository(probe).any_active_on_silent_rigs(ACTIVE_STATUSES, cutoff):
            return 0
    with factory() as session, session.begin():
        return len(interrupt_stale_sessions(session, now, timeout_s))


def _sweep_dependency(request: Request) -> None:
    state = request.app.state
    clock: Callable[[], datetime] = state.clock
    sweep_now(state.session_factory, clock(), state.settings.rig_heartbeat_timeout_s)


#: ``dependencies=[FreshSessions]`` on routes that read sessions (runs before their SessionDep).
FreshSessions = Depends(_sweep_dependency)
