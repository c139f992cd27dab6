"""Final session statuses, kept on disk until the backend has them.

A session's end (completed, aborted, interrupted) is told to the backend only
after the session's tasks have left the outbox: the backend then sees every
kept attempt before the session closes, and validation that refuses tasks
into a closed session never refuses our own. Reports live as small files, so
neither a backend outage nor a gateway restart loses one.

While a recorded run is in progress, ``active.json`` names its session. If the
gateway dies (kill -9, power cut) the file is still there at the next start:
:meth:`SessionReports.recover` turns it into an *interrupted* report with the
reason "gateway restarted", which the uploader sends once the tasks the crash
recovery rebuilt from the journal are uploaded (gateway.session.recovery).
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path

from gateway.session.outbox import atomic_write

__all__ = ["RESTART_REASON", "SessionReport", "SessionReports"]

log = logging.getLogger("gateway.reports")

RESTART_REASON = "gateway restarted during the session (killed or lost power)"


@dataclass(frozen=True)
class SessionReport:
    session_id: str
    status: str  # completed | aborted | interrupted
    reason: str | None


class SessionReports:
    def __init__(self, directory: Path) -> None:
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self._active = self.directory / "active.json"

    # ------------------------------------------------------- the run in progress
    def begin(self, session_id: str) -> None:
        """A recorded run starts: remember it until its end is queued."""
        atomic_write(self._active, json.dumps({"session_id": session_id}).encode())

    def end(self, session_id: str, status: str, reason: str | None) -> None:
        """The run ended: queue its final status, then forget it as active."""
        self.put(SessionReport(session_id, status, reason))
        self._active.unlink(missing_ok=True)

    def recover(self) -> str | None:
        """At start-up: a run the last process never ended becomes an interrupted report."""
        try:
            session_id = json.loads(self._active.read_text())["session_id"]
        except FileNotFoundError:
            return None
        except (OSError, ValueError, KeyError, TypeError):
            log.error("unreadable %s left in place", self._active)
            return None
        if not isinstance(session_id, str):
            return None
        self.end(session_id, "interrupted", RESTART_REASON)
        log.warning(
            "session %s was running when the gateway stopped: reporting it "
            "interrupted once its kept tasks are uploaded",
            session_id,
        )
        return session_id

    # ------------------------------------------------------------- the queue
    def put(self, report: SessionReport) -> None:
        record = {"session_id": report.session_id, "status": report.status, "reason": report.reason}
        atomic_write(self._path(report.session_id), json.dumps(record).encode())

    def pending(self) -> list[SessionReport]:
        found = []
        for path in sorted(self.directory.glob("report-*.json"), key=_mtime):
            try:
                raw = json.loads(path.read_text())
                found.append(
                    SessionReport(str(raw["session_id"]), str(raw["status"]), raw.get("reason"))
                )
            except (OSError, ValueError, KeyError, TypeError):
                log.error("unreadable session report %s left in place", path)
        return found

    def done(self, session_id: str) -> None:
        self._path(session_id).unlink(missing_ok=True)

    def _path(self, session_id: str) -> Path:
        safe = "".join(c for c in session_id if c.isalnum() or c == "-")[:64]
        return self.directory / f"report-{safe}.json"


def _mtime(path: Path) -> float:
    try:
        return path.stat().st_mtime
    except OSError:
        return 0.0
