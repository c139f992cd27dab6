"""HTTP client for the backend's gateway endpoints (rig token auth)."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from typing import Any

import httpx

__all__ = ["BackendClient", "PermanentUploadError", "TransientUploadError", "UploadAck"]


class TransientUploadError(Exception):
    """Network trouble or a 5xx/429: try again later."""


class PermanentUploadError(Exception):
    """The backend refused this body for good (409, 422, 404, 413): keep it aside."""


@dataclass(frozen=True)
class UploadAck:
    sha256: str
    score: float | None
    replayed: bool


class BackendClient:
    def __init__(
        self,
        base_url: str,
        rig_token: str,
        *,
        timeout_s: float = 30.0,
        transport: httpx.AsyncBaseTransport | None = None,
    ) -> None:
        self._client = httpx.AsyncClient(
            base_url=base_url.rstrip("/") + "/api/v1",
            headers={"Authorization": f"Bearer {rig_token}"},
            timeout=timeout_s,
            transport=transport,
        )

    async def close(self) -> None:
        await self._client.aclose()

    async def upload_task(self, task_id: str, body: bytes, sha256: str) -> UploadAck:
        try:
            response = await self._client.post(
                "/rig/tasks",
                content=body,
                headers={
                    "Idempotency-Key": task_id,
                    "X-Content-SHA256": sha256,
                    "Content-Type": "application/vnd.apache.parquet",
                },
            )
        except httpx.HTTPError as exc:
            raise TransientUploadError(f"{type(exc).__name__}: {exc}") from None
        if response.status_code == 200:
            data = response.json()
            return UploadAck(
                sha256=str(data.get("sha256", "")),
                score=data.get("score"),
                replayed=bool(data.get("replayed")),
            )
        message = _error_message(response)
        if response.status_code in (404, 409, 413, 422):
            raise PermanentUploadError(f"{response.status_code}: {message}")
        raise TransientUploadError(f"{response.status_code}: {message}")

    async def heartbeat(self, body: dict[str, Any]) -> dict[str, Any]:
        response = await self._client.post("/rig/heartbeat", json=body)
        response.raise_for_status()
        result: dict[str, Any] = response.json()
        return result

    async def ended_logins(self, sids: list[str]) -> set[str]:
        """Which of these ticket logins (claim ``sid``) have ended (signed out, expired,
        revoked, user deactivated): their websockets are closed."""
        response = await self._client.post("/rig/tickets/check", json={"sids": sids})
        response.raise_for_status()
        ended = response.json().get("ended", [])
        return {str(s) for s in ended} if isinstance(ended, list) else set()

    async def create_session(
        self,
        subject_code: str | None,
        protocol_name: str | None,
        protocol: dict[str, Any] | None = None,
        *,
        subject_id: int | None = None,
    ) -> dict[str, Any]:
        """Schedule a session for a subject (by code, or by the backend's id) on this rig.

        Batch mode and console starts that name a subject; returns the assignment.
        """
        body: dict[str, Any] = (
            {"subject_id": subject_id} if subject_id is not None else {"subject_code": subject_code}
        )
        if protocol is not None:
            body["protocol"] = protocol
        else:
            body["protocol_name"] = protocol_name
        response = await self._client.post("/rig/sessions", json=body)
        if response.status_code != 201:
            raise PermanentUploadError(f"{response.status_code}: {_error_message(response)}")
        result: dict[str, Any] = response.json()
        return result

    async def report_status(
        self,
        session_id: str,
        status: str,
        reason: str | None = None,
        *,
        at: datetime | None = None,
    ) -> None:
        """``at``: the rig's time of the change (a fast run's simulated clock); None: now."""
        body: dict[str, str | None] = {"status": status, "reason": reason}
        if at is not None:
            body["at"] = at.isoformat()
        response = await self._client.post(f"/rig/sessions/{session_id}/status", json=body)
        if response.status_code not in (200, 409):
            response.raise_for_status()


def _error_message(response: httpx.Response) -> str:
    try:
        return str(response.json()["error"]["message"])
    except (ValueError, KeyError, TypeError):
        return response.text[:200]
