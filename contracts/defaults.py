"""Defaults both processes must agree on: the control tick, the ports a
development install listens on, and the development secret that every other
environment must refuse."""

from __future__ import annotations

from typing import Final

__all__ = [
    "BACKEND_PORT",
    "DEFAULT_BACKEND_ORIGIN",
    "DEFAULT_GATEWAY_WS_URL",
    "DEFAULT_SECRET_KEY",
    "GATEWAY_WS_PORT",
    "INT32_MAX",
    "ROM_CHECK_MIN_SPAN_DEG",
    "SAMPLE_RATE_HZ",
    "TICK_S",
]

#: One control tick, s (SPEC: the loop and every recorded channel run at 1 kHz).
TICK_S: Final = 1e-3
#: Samples per second on the websocket and in recordings: one per tick.
SAMPLE_RATE_HZ: Final = 1000

#: The backend's HTTP port (``DUET_PORT``).
BACKEND_PORT: Final = 8000
#: The gateway's websocket port (``DUET_GATEWAY_WS_PORT``).
GATEWAY_WS_PORT: Final = 8765
#: Where a gateway finds the backend, and a backend tells browsers the gateway is,
#: when nothing is configured (one machine, development).
DEFAULT_BACKEND_ORIGIN: Final = f"http://127.0.0.1:{BACKEND_PORT}"
DEFAULT_GATEWAY_WS_URL: Final = f"ws://127.0.0.1:{GATEWAY_WS_PORT}/ws"

#: The backend's secret key when none is set: accepted in development only
#: (backend.settings refuses it elsewhere).
DEFAULT_SECRET_KEY: Final = "duet-development-secret-change-me"

#: Largest integer the backend stores (a PostgreSQL ``integer``): ids, and the
#: phase/task/attempt numbers of an upload.
INT32_MAX: Final = 2**31 - 1

#: Smallest range of motion a rig-measured check may record, ° (issue 16): less is
#: a handle that was not moved, not a range. The gateway refuses to capture it and
#: the backend to store a passive/active assessment with it.
ROM_CHECK_MIN_SPAN_DEG: Final = 5.0
