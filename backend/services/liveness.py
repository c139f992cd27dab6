"""Sessions whose gateway went silent become 'interrupted' (issue 12 item 5). Never commits.

A gateway killed mid-session (kill -9, power cut, a crashed host) cannot say
so; the backend only notices that its heartbeats stopped. Once the rig has
been silent for longer than ``rig_heartbeat_timeout_s``, each of its running
or paused sessions becomes *interrupted*, stamped with the moment the silence
became overdue (last heartbeat + timeout, so the sweep and any later sweep
agree on it) and a reason that says what the backend knows. The gateway's
crash recovery later reports its own final word ("gateway restarted"), and a
gateway that was only cut off and comes back still running the session puts
it back to running (:func:`backend.services.rigs.heartbeat`).

The decision is pure (:func:`overdue_at`); :func:`interrupt_stale_sessions`
applies it with an injected ``now``, so tests move a fake clock instead of
sleeping. It runs from a periodic task in the app's lifespan and, lazily,
before the requests that read sessions (``backend.api.liveness``).
"""

from __future__ import annotations

from datetime import datetime, timedelta

from sqlalchemy.orm import Session

from backend.db.models import TrainingSession
from backend.db.repositories.liveness import LivenessRepository
from backend.services.sessions import set_status

__all__ = ["ACTIVE_STATUSES", "interrupt_stale_sessions", "overdue_at", "silence_reason"]

#: Statuses that need a live gateway behind them.
ACTIVE_STATUSES = ("running", "paused")


def overdue_at(
    last_seen_at: datetime | None, started_at: datetime | None, now: datetime, timeout_s: float
) -> datetime | None:
    """When the rig's silence became overdue, or None while it still counts as alive.

    A rig never heard from is measured from the session's start.
    """
    since = last_seen_at or started_at
    if since is None:
        return None
    deadline = since + timedelta(seconds=timeout_s)
    return deadline if now >= deadline else None


def silence_reason(last_seen_at: datetime | None, timeout_s: float) -> str:
    heard = last_seen_at.isoformat(timespec="seconds") if last_seen_at else "never"
    return (
        f"gateway stopped sending heartbeats (last heard {heard}; "
        f"timeout {timeout_s:g} s): the rig's process may have been killed or lost power"
    )


def interrupt_stale_sessions(
    session: Session, now: datetime, timeout_s: float
) -> list[TrainingSession]:
    """Mark every running/paused session on a silent rig interrupted; returns them."""
    cutoff = now - timedelta(seconds=timeout_s)
    changed = []
    for training_session, last_seen_at in LivenessRepository(session).active_on_silent_rigs(
        ACTIVE_STATUSES, cutoff
    ):
        at = overdue_at(last_seen_at, training_session.started_at, now, timeout_s)
        if at is None:
            continue
        set_status(
            session,
            training_session,
            "interrupted",
            at,
            actor_id=None,
            reason=silence_reason(last_seen_at, timeout_s),
        )
        changed.append(training_session)
    return changed


def heard_again(
    session: Session, rig_id: int, active_session_id: str | None, now: datetime
) -> TrainingSession | None:
    """A heartbeat names the session it is running: an interrupted one runs again.

    That is the cut-off-but-alive case (a network outage longer than the
    timeout); the audit trail keeps the interruption.
    """
    if active_session_id is None:
        return None
    found = session.get(TrainingSession, active_session_id)
    if found is None or found.rig_id != rig_id or found.status != "interrupted":
        return None
    return set_status(session, found, "running", now, actor_id=None, reason="gateway heard again")
