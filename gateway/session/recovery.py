"""After a crash: turn in-flight journals into aborted tasks in the outbox.

Only recorded runs keep a journal, so only they come back; the session's
own end is reported by gateway.session.reports once these are uploaded.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gateway.session.journal import TaskJournal
from gateway.session.outbox import Outbox
from gateway.session.recorder import RecordedTask, placeholder_channels, ring_to_channels
from gateway.session.recording import encode_task

__all__ = ["recover_interrupted_tasks"]


def recover_interrupted_tasks(
    journal: TaskJournal, outbox: Outbox, dt_s: float = 1e-3
) -> list[str]:
    def finish(metadata: dict[str, Any], columns: dict[str, np.ndarray]) -> None:
        first = int(columns["tick"][0]) if len(columns["tick"]) else None
        channels = (
            ring_to_channels(RecordedTask(columns, 0, first), dt_s) if first is not None else {}
        )
        metadata = {
            **metadata,
            "status": "aborted",
            "fault_reason": metadata.get("fault_reason") or "gateway stopped during the task",
        }
        if not channels:
            channels = placeholder_channels()
        if metadata["task_id"] not in {e.task_id for e in outbox.pending()}:
            session_id = metadata.get("session_id")
            body, problem = encode_task(metadata, channels)
            outbox.put(
                metadata["task_id"],
                body,
                session_id=session_id if isinstance(session_id, str) else None,
                rejected_reason=problem,
            )

    return journal.recover(finish)
