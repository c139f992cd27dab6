"""Quiet the access log: the rig's heartbeat arrives every few seconds and would
otherwise fill ``make run``'s terminal with one INFO line each.

A successful heartbeat (status below 400) is dropped unless the access logger is
at DEBUG, where it is kept and labelled DEBUG; a failed one (4xx, 5xx) keeps its
line, because a rig that cannot report is something to see.
"""

from __future__ import annotations

import copy
import logging
from typing import Any

HEARTBEAT_PATH = "/api/v1/rig/heartbeat"
ACCESS_LOGGER = "uvicorn.access"


class QuietHeartbeats(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        # uvicorn's access record: args = (client, method, path, http_version, status).
        args = record.args
        if not isinstance(args, tuple) or len(args) != 5:
            return True
        path, status = str(args[2]), args[4]
        if path.split("?", 1)[0] != HEARTBEAT_PATH or not isinstance(status, int) or status >= 400:
            return True
        if logging.getLogger(ACCESS_LOGGER).isEnabledFor(logging.DEBUG):
            record.levelno, record.levelname = logging.DEBUG, "DEBUG"
            return True
        return False


def uvicorn_log_config() -> dict[str, Any]:
    """uvicorn's own logging config with :class:`QuietHeartbeats` on the access logger."""
    from uvicorn.config import LOGGING_CONFIG

    config: dict[str, Any] = copy.deepcopy(LOGGING_CONFIG)
    config.setdefault("filters", {})["quiet_heartbeats"] = {"()": QuietHeartbeats}
    config["loggers"][ACCESS_LOGGER].setdefault("filters", []).append("quiet_heartbeats")
    return config
