"""Uploads the outbox, oldest first, with exponential backoff; survives downtime and restarts.

After the tasks, the sessions' final statuses (gateway.session.reports): each
is sent once none of its session's tasks is still waiting.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import random
from collections.abc import Awaitable, Callable

import httpx

from gateway.backoff import Backoff
from gateway.session.backend_client import (
    BackendClient,
    PermanentUploadError,
    TransientUploadError,
)
from gateway.session.outbox import Outbox
from gateway.session.reports import SessionReports

__all__ = ["Uploader"]

log = logging.getLogger("gateway.uploader")


class Uploader:
    def __init__(
        self,
        outbox: Outbox,
        client: BackendClient,
        *,
        initial_backoff_s: float = 1.0,
        max_backoff_s: float = 60.0,
        idle_poll_s: float = 1.0,
        sleep: Callable[[float], Awaitable[None]] = asyncio.sleep,
        rng: random.Random | None = None,
        reports: SessionReports | None = None,
    ) -> None:
        self.outbox = outbox
        self.reports = reports
        self.reported = 0
        self.client = client
        self.backoff = Backoff(initial_backoff_s, 2.0, max_backoff_s)
        self._failures = 0  # failed rounds in a row
        self.idle_poll_s = idle_poll_s
        self._sleep = sleep
        self._rng = rng or random.Random()
        self._wake = asyncio.Event()
        self.backoff_s = 0.0
        self.uploaded = 0
        self.last_error: str | None = None

    def notify(self) -> None:
        """A new task is in the outbox: try now instead of at the next poll."""
        self._wake.set()

    async def run_once(self) -> bool:
        """Try every pending task once; False when a transient error says 'back off'."""
        for entry in self.outbox.pending():
            try:
                ack = await self.client.upload_task(entry.task_id, entry.body(), entry.sha256)
            except TransientUploadError as exc:
                self.outbox.record_attempt(entry, str(exc))
                self.last_error = str(exc)
                log.warning("upload of task %s failed, will retry: %s", entry.task_id, exc)
                return False
            except PermanentUploadError as exc:
                self.outbox.reject(entry, str(exc))
                self.last_error = str(exc)
                log.error(
                    "backend refused task %s; kept in outbox/rejected: %s", entry.task_id, exc
                )
                continue
            if self.outbox.confirm(entry, ack.sha256):
                self.uploaded += 1
                log.info("task %s uploaded (score %s)", entry.task_id, ack.score)
            else:
                # Never delete a local copy the backend does not provably hold.
                self.outbox.record_attempt(entry, "checksum echo mismatch")
                self.last_error = "checksum echo mismatch"
                return False
        if not await self._send_reports():
            return False
        self.last_error = None
        return True

    async def _send_reports(self) -> bool:
        if self.reports is None:
            return True
        waiting = self.outbox.pending_sessions()
        for report in self.reports.pending():
            if report.session_id in waiting:
                continue  # its tasks first
            try:
                await self.client.report_status(report.session_id, report.status, report.reason)
            except httpx.HTTPStatusError as exc:
                if exc.response.status_code >= 500 or exc.response.status_code == 429:
                    self.last_error = f"session report: {exc.response.status_code}"
                    return False
                # The backend will never take it (unknown session, another rig's).
                log.error(
                    "backend refused the final status %s of session %s: %s",
                    report.status,
                    report.session_id,
                    exc.response.text[:200],
                )
            except httpx.HTTPError as exc:
                self.last_error = f"session report: {type(exc).__name__}: {exc}"
                log.warning(
                    "could not report session %s %s, will retry: %s",
                    report.session_id,
                    report.status,
                    exc,
                )
                return False
            else:
                self.reported += 1
                log.info(
                    "session %s reported %s (%s)",
                    report.session_id,
                    report.status,
                    report.reason or "no reason",
                )
            self.reports.done(report.session_id)
        return True

    async def run(self) -> None:
        while True:
            ok = await self.run_once()
            if ok:
                self._failures = 0
                self.backoff_s = 0.0
                self._wake.clear()
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(self._wake.wait(), timeout=self.idle_poll_s)
                continue
            self._failures += 1
            self.backoff_s = self.backoff.delay_s(self._failures)
            # Full jitter so many rigs coming back after an outage do not stampede.
            await self._sleep(self._rng.uniform(0.5, 1.0) * self.backoff_s)
