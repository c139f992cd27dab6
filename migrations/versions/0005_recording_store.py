"""recordings move out of the database into the content-addressed recording store

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-17 18:10:00

Each BLOB is written to the store the settings name (DUET_RECORDINGS_DIR), its
row keeps the hash and size, then the column goes. One row at a time, so a
database of a thousand 2 MB recordings never sits in memory at once. The
store's writes are durable before the migration's transaction commits; if the
migration fails, the rows keep their BLOBs and the store only has extra,
unreferenced objects. Downgrade reads every object back (hash-checked) into
the column.
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

from backend.recordings.store import RecordingStore, open_recording_store
from backend.settings import get_settings

revision: str = "0005"
down_revision: str | None = "0004"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

_recordings = sa.table(
    "recordings",
    sa.column("task_id", sa.String()),
    sa.column("size_bytes", sa.Integer()),
    sa.column("sha256", sa.String()),
    sa.column("content", sa.LargeBinary()),
)


def _store() -> RecordingStore:
    # The caller may hand the store over (backend.db.migrate.upgrade does);
    # otherwise the environment's settings say where it is, as for the server.
    store: RecordingStore | None = op.get_context().config.attributes.get("recording_store")
    return store if store is not None else open_recording_store(get_settings())


def upgrade() -> None:
    conn = op.get_bind()
    task_ids = conn.execute(sa.select(_recordings.c.task_id)).scalars().all()
    if task_ids:
        store = _store()
        for task_id in task_ids:
            content = conn.execute(
                sa.select(_recordings.c.content).where(_recordings.c.task_id == task_id)
            ).scalar_one()
            sha256 = store.put(bytes(content))
            # The bytes are the truth: the row's hash becomes theirs (it was already, at ingest).
            conn.execute(
                sa.update(_recordings)
                .where(_recordings.c.task_id == task_id)
                .values(sha256=sha256, size_bytes=len(content))
            )
    with op.batch_alter_table("recordings") as batch:
        batch.drop_column("content")
        batch.create_index(batch.f("ix_recordings_sha256"), ["sha256"], unique=False)


def downgrade() -> None:
    with op.batch_alter_table("recordings") as batch:
        batch.drop_index(batch.f("ix_recordings_sha256"))
        batch.add_column(sa.Column("content", sa.LargeBinary(), nullable=True))
    conn = op.get_bind()
    rows = conn.execute(sa.select(_recordings.c.task_id, _recordings.c.sha256)).all()
    if rows:
        store = _store()
        for task_id, sha256 in rows:
            conn.execute(
                sa.update(_recordings)
                .where(_recordings.c.task_id == task_id)
                .values(content=store.get(sha256))
            )
    with op.batch_alter_table("recordings") as batch:
        batch.alter_column("content", existing_type=sa.LargeBinary(), nullable=False)
