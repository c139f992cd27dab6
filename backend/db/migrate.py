"""Run Alembic migrations programmatically (used by the CLI, `make run` and tests)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from alembic import command
from alembic.config import Config

from backend.settings import PROJECT_ROOT

if TYPE_CHECKING:
    from backend.recordings.store import RecordingStore

__all__ = ["alembic_config", "downgrade", "upgrade"]


def alembic_config(database_url: str, recording_store: RecordingStore | None = None) -> Config:
    config = Config(str(PROJECT_ROOT / "alembic.ini"))
    config.set_main_option("script_location", str(PROJECT_ROOT / "migrations"))
    # Percent signs in passwords would otherwise be read as interpolation.
    config.set_main_option("sqlalchemy.url", database_url.replace("%", "%%"))
    # Data migrations that move recordings (0005) use this store; without one
    # they open the store DUET_RECORDINGS_* name, as the server would.
    config.attributes["recording_store"] = recording_store
    return config


def upgrade(
    database_url: str, revision: str = "head", *, recording_store: RecordingStore | None = None
) -> None:
    command.upgrade(alembic_config(database_url, recording_store), revision)


def downgrade(
    database_url: str, revision: str = "base", *, recording_store: RecordingStore | None = None
) -> None:
    command.downgrade(alembic_config(database_url, recording_store), revision)
