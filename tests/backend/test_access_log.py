"""backend.access_log: successful rig heartbeats leave the access log; everything else stays."""

from __future__ import annotations

import logging
from collections.abc import Iterator

import pytest

from backend.access_log import ACCESS_LOGGER, QuietHeartbeats, uvicorn_log_config


def access_record(path: str, status: int) -> logging.LogRecord:
    # The shape uvicorn's httptools/h11 protocols log with.
    return logging.LogRecord(
        ACCESS_LOGGER,
        logging.INFO,
        __file__,
        0,
        '%s - "%s %s HTTP/%s" %d',
        ("127.0.0.1:5555", "POST", path, "1.1", status),
        None,
    )


@pytest.fixture
def access_level() -> Iterator[logging.Logger]:
    logger = logging.getLogger(ACCESS_LOGGER)
    before = logger.level
    logger.setLevel(logging.INFO)
    yield logger
    logger.setLevel(before)


def test_a_successful_heartbeat_is_dropped_at_info(access_level: logging.Logger) -> None:
    assert not QuietHeartbeats().filter(access_record("/api/v1/rig/heartbeat", 200))
    assert not QuietHeartbeats().filter(access_record("/api/v1/rig/heartbeat?x=1", 204))


@pytest.mark.parametrize("status", [401, 403, 422, 500, 503])
def test_a_failed_heartbeat_keeps_its_line(access_level: logging.Logger, status: int) -> None:
    record = access_record("/api/v1/rig/heartbeat", status)
    assert QuietHeartbeats().filter(record)
    assert record.levelno == logging.INFO


@pytest.mark.parametrize("path", ["/api/v1/health", "/api/v1/rig/heartbeats", "/api/v1/me"])
def test_other_requests_keep_their_line(access_level: logging.Logger, path: str) -> None:
    assert QuietHeartbeats().filter(access_record(path, 200))


def test_at_debug_a_heartbeat_is_kept_as_a_debug_line(access_level: logging.Logger) -> None:
    access_level.setLevel(logging.DEBUG)
    record = access_record("/api/v1/rig/heartbeat", 200)
    assert QuietHeartbeats().filter(record)
    assert (record.levelno, record.levelname) == (logging.DEBUG, "DEBUG")


def test_a_record_of_another_shape_passes() -> None:
    record = logging.LogRecord(ACCESS_LOGGER, logging.INFO, __file__, 0, "plain", None, None)
    assert QuietHeartbeats().filter(record)


def test_the_uvicorn_config_puts_the_filter_on_the_access_logger_only() -> None:
    config = uvicorn_log_config()
    assert config["filters"]["quiet_heartbeats"]["()"] is QuietHeartbeats
    assert config["loggers"][ACCESS_LOGGER]["filters"] == ["quiet_heartbeats"]
    assert "filters" not in config["loggers"]["uvicorn.error"]
    # uvicorn's module-level default is left as it was (a deep copy).
    from uvicorn.config import LOGGING_CONFIG

    assert "filters" not in LOGGING_CONFIG["loggers"][ACCESS_LOGGER]
