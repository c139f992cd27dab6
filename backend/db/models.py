"""ORM models.

One relationship only: ``User.subject`` (many-to-one, ``lazy="joined"``: loaded with
the user in the same query, since every answer about a user shows it). Every other
link is a plain foreign key, and repositories load what they need with explicit
queries, so no attribute access runs a query behind the caller's back.
"""

from __future__ import annotations

from datetime import date, datetime

from sqlalchemy import (
    JSON,
    CheckConstraint,
    Date,
    Float,
    ForeignKey,
    Index,
    Integer,
    String,
    Text,
    UniqueConstraint,
    false,
)
from sqlalchemy.ext.hybrid import hybrid_property
from sqlalchemy.orm import Mapped, mapped_column, relationship

from backend.db.base import Base, UTCDateTime, utcnow
from training import catalogue

__all__ = [
    "Assessment",
    "AssessmentVersion",
    "AuditEvent",
    "AuthSession",
    "LoginFailure",
    "LoginThrottle",
    "Recording",
    "Rig",
    "RigSubject",
    "SessionPhase",
    "Subject",
    "TaskAdjustment",
    "TaskAttempt",
    "TrainingSession",
    "User",
]


class User(Base):
    __tablename__ = "users"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    email: Mapped[str] = mapped_column(String(254), unique=True)
    full_name: Mapped[str | None] = mapped_column(String(200))
    role: Mapped[str] = mapped_column(String(16))
    password_hash: Mapped[str] = mapped_column(String(255))
    is_active: Mapped[bool] = mapped_column(default=True)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)
    # Set when an admin resets the password (the generated one was seen by the admin);
    # cleared when the user changes it. The front end sends such a user to change it.
    must_change_password: Mapped[bool] = mapped_column(default=False, server_default=false())
    # A subject-role login is linked to one subject record (and a record to at most one
    # login); it trains only that record. Other roles have none.
    subject_id: Mapped[int | None] = mapped_column(
        # use_alter: subjects.created_by_id points back at users; this breaks the cycle.
        ForeignKey("subjects.id", ondelete="RESTRICT", use_alter=True),
        unique=True,
    )
    # Many-to-one, loaded with the user (one join): every answer about a user shows it.
    subject: Mapped[Subject | None] = relationship(lazy="joined", foreign_keys=[subject_id])

    __table_args__ = (
        CheckConstraint("role IN ('admin', 'therapist', 'subject')", name="role_known"),
        CheckConstraint("role = 'subject' OR subject_id IS NULL", name="subject_link_role"),
    )


class AuthSession(Base):
    """A login: the browser cookie and the Bearer token are the same opaque secret.

    Only an HMAC of the token is stored, so a database dump does not hand out logins.
    """

    __tablename__ = "auth_sessions"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="CASCADE"), index=True)
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)
    expires_at: Mapped[datetime] = mapped_column(UTCDateTime())
    revoked_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
    #: The login's latest use (a signed-in request), at most a minute stale: it is
    #: written only when a minute has passed, not on every request. NULL on logins from
    #: before the idle timeout: created_at counts. Older than DUET_SESSION_IDLE_S: ended.
    last_seen_at: Mapped[datetime | None] = mapped_column(UTCDateTime())


class LoginFailure(Base):
    """Failed logins, kept in the database so the rate limit holds across workers."""

    __tablename__ = "login_failures"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    email: Mapped[str] = mapped_column(String(254))
    address: Mapped[str] = mapped_column(String(64))
    at: Mapped[datetime] = mapped_column(UTCDateTime())

    __table_args__ = (
        Index("ix_login_failures_email_at", "email", "at"),
        Index("ix_login_failures_address_at", "address", "at"),
    )


class LoginThrottle(Base):
    """Sign-in attempt counters, one row per (account, address), updated atomically.

    ``email`` is the lower-cased address typed at sign-in (known or not, so the answer
    reveals nothing); the row with ``email == "*"`` counts the address's failures on all
    accounts (the per-address ceiling). ``failures`` counts attempts let through to the
    password check that did not succeed (a success resets the pair and gives back its
    place in the address count); ``blocked_until`` is when the next attempt is let
    through. Counted before the check, in one UPDATE, so concurrent attempts can never
    pass more checks than the limit (backend.auth.throttle).
    """

    __tablename__ = "login_throttle"

    email: Mapped[str] = mapped_column(String(254), primary_key=True)
    address: Mapped[str] = mapped_column(String(64), primary_key=True)
    failures: Mapped[int] = mapped_column(Integer, default=0)
    first_at: Mapped[datetime] = mapped_column(UTCDateTime())
    last_at: Mapped[datetime] = mapped_column(UTCDateTime())
    blocked_until: Mapped[datetime | None] = mapped_column(UTCDateTime())


class Subject(Base):
    """A pseudonymous subject record. Never hard-deleted: archived_at marks retirement."""

    __tablename__ = "subjects"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    code: Mapped[str] = mapped_column(String(32), unique=True)
    year_of_birth: Mapped[int | None] = mapped_column(Integer)
    sex: Mapped[str | None] = mapped_column(String(16))
    height_cm: Mapped[float | None] = mapped_column(Float)
    weight_kg: Mapped[float | None] = mapped_column(Float)
    dominant_hand: Mapped[str | None] = mapped_column(String(16))
    impaired_side: Mapped[str | None] = mapped_column(String(8))
    diagnosis: Mapped[str | None] = mapped_column(Text)
    group_label: Mapped[str | None] = mapped_column(String(64), index=True)
    notes: Mapped[str | None] = mapped_column(Text)
    rom_left_min_deg: Mapped[float | None] = mapped_column(Float)
    rom_left_max_deg: Mapped[float | None] = mapped_column(Float)
    rom_right_min_deg: Mapped[float | None] = mapped_column(Float)
    rom_right_max_deg: Mapped[float | None] = mapped_column(Float)
    #: A therapist's reset of the adapted difficulty (SPEC §8): sessions
    #: that started before it no longer set where the next one starts (docs/metrics.md).
    difficulty_reset_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
    created_by_id: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow, onupdate=utcnow)
    archived_at: Mapped[datetime | None] = mapped_column(UTCDateTime())

    __table_args__ = (
        CheckConstraint(
            "rom_left_min_deg IS NULL OR rom_left_max_deg IS NULL "
            "OR rom_left_min_deg < rom_left_max_deg",
            name="rom_left_ordered",
        ),
        CheckConstraint(
            "rom_right_min_deg IS NULL OR rom_right_max_deg IS NULL "
            "OR rom_right_min_deg < rom_right_max_deg",
            name="rom_right_ordered",
        ),
    )


class AuditEvent(Base):
    """Who did what to which record, when and from where: append-only, hash-chained.

    Written only through ``backend.services.audit.record``. The database refuses
    UPDATE and DELETE (and TRUNCATE on PostgreSQL) on this table with triggers
    (migration 0011; ``backend.db.audit_guard`` for schemas made by create_all), and
    each row's ``hash`` chains it to the previous row (``backend.services.audit_chain``).
    ``user_id`` has no foreign key on purpose: the actor's email and role are copied
    in, so the row keeps who it was whatever later happens to the account.
    """

    __tablename__ = "audit_events"

    # Assigned by the writer under the chain lock (head + 1), not by a sequence.
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=False)
    at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow, index=True)
    user_id: Mapped[int | None] = mapped_column(Integer, index=True)
    actor_email: Mapped[str | None] = mapped_column(String(254))
    actor_role: Mapped[str | None] = mapped_column(String(16))
    address: Mapped[str | None] = mapped_column(String(64))
    action: Mapped[str] = mapped_column(String(64), index=True)
    entity: Mapped[str] = mapped_column(String(32))
    entity_id: Mapped[str | None] = mapped_column(String(64))
    detail: Mapped[dict[str, object] | None] = mapped_column(JSON)
    prev_hash: Mapped[str] = mapped_column(String(64))
    hash: Mapped[str] = mapped_column(String(64), unique=True)

    __table_args__ = (Index("ix_audit_events_entity", "entity", "entity_id"),)


class Rig(Base):
    """A registered rig (one gateway). Its token is shown once and stored as an HMAC digest."""

    __tablename__ = "rigs"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(64), unique=True)
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)
    last_seen_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
    last_status: Mapped[dict[str, object] | None] = mapped_column(JSON)
    retired_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
    #: When the current token was issued (registration or the last rotation).
    token_issued_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
    #: When the token last authenticated a request (written at most once a minute).
    token_last_used_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
    #: Set by a revoke: the token stops working at once; a rotation issues a new one.
    token_revoked_at: Mapped[datetime | None] = mapped_column(UTCDateTime())


class RigSubject(Base):
    """A subject assigned to a rig: the rig may open sessions for them itself (batch runs,
    console starts naming the subject). Staff edit these; other sessions staff schedule."""

    __tablename__ = "rig_subjects"

    rig_id: Mapped[int] = mapped_column(ForeignKey("rigs.id", ondelete="CASCADE"), primary_key=True)
    subject_id: Mapped[int] = mapped_column(
        ForeignKey("subjects.id", ondelete="CASCADE"), primary_key=True, index=True
    )
    assigned_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)


class TrainingSession(Base):
    """One visit: a subject on a rig running a protocol (SPEC §6)."""

    __tablename__ = "training_sessions"

    id: Mapped[str] = mapped_column(String(36), primary_key=True)  # UUID, also the gateway's key
    subject_id: Mapped[int] = mapped_column(ForeignKey("subjects.id", ondelete="RESTRICT"))
    rig_id: Mapped[int] = mapped_column(ForeignKey("rigs.id", ondelete="RESTRICT"), index=True)
    protocol_name: Mapped[str] = mapped_column(String(100))
    protocol_spec: Mapped[dict[str, object]] = mapped_column(JSON)
    position_limits: Mapped[dict[str, object]] = mapped_column(JSON)
    status: Mapped[str] = mapped_column(String(16), default="scheduled")
    created_by_id: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
    ended_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
    #: When the backend stopped hearing from the gateway running it (or the
    #: gateway said it restarted); kept if the session later ends otherwise.
    interrupted_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
    #: Why it ended as it did (aborted, interrupted), in plain words.
    status_reason: Mapped[str | None] = mapped_column(Text)
    notes: Mapped[str | None] = mapped_column(Text)

    __table_args__ = (
        Index("ix_training_sessions_subject_created", "subject_id", "created_at"),
        CheckConstraint(
            "status IN ('scheduled', 'running', 'paused', 'completed', 'aborted', 'interrupted')",
            name="status_known",
        ),
    )


class SessionPhase(Base):
    __tablename__ = "session_phases"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    session_id: Mapped[str] = mapped_column(
        ForeignKey("training_sessions.id", ondelete="CASCADE"), index=True
    )
    phase_index: Mapped[int] = mapped_column(Integer)
    name: Mapped[str] = mapped_column(String(100))
    mode: Mapped[str] = mapped_column(String(32))
    direction: Mapped[str] = mapped_column(String(32))
    pattern: Mapped[str] = mapped_column(String(32))
    task_count: Mapped[int] = mapped_column(Integer)

    __table_args__ = (
        UniqueConstraint("session_id", "phase_index", name="uq_session_phases_index"),
    )


class TaskAttempt(Base):
    """One run of one task (every attempt kept, practice runs included), with its metrics.

    The id is the gateway's task UUID: the upload's Idempotency-Key.
    """

    __tablename__ = "task_attempts"

    id: Mapped[str] = mapped_column(String(36), primary_key=True)
    session_id: Mapped[str] = mapped_column(ForeignKey("training_sessions.id", ondelete="CASCADE"))
    phase_index: Mapped[int] = mapped_column(Integer)
    task_index: Mapped[int] = mapped_column(Integer)
    attempt: Mapped[int] = mapped_column(Integer)
    kind: Mapped[str] = mapped_column(String(16))  # practice | task
    status: Mapped[str] = mapped_column(String(16))  # completed | aborted
    fault_reason: Mapped[str | None] = mapped_column(Text)
    mode: Mapped[str] = mapped_column(String(32))
    direction: Mapped[str] = mapped_column(String(32))
    pattern: Mapped[str] = mapped_column(String(32))
    measured_side: Mapped[int] = mapped_column(Integer)
    parameters: Mapped[dict[str, object]] = mapped_column(JSON)
    started_at: Mapped[datetime] = mapped_column(UTCDateTime())
    duration_s: Mapped[float] = mapped_column(Float)
    sample_count: Mapped[int] = mapped_column(Integer)
    passed: Mapped[bool | None] = mapped_column()
    score: Mapped[float | None] = mapped_column(Float)
    theta_bar_deg: Mapped[float | None] = mapped_column(Float)
    theta_sd_deg: Mapped[float | None] = mapped_column(Float)
    omega_sd_dps: Mapped[float | None] = mapped_column(Float)
    theta_md_deg: Mapped[float | None] = mapped_column(Float)
    omega_md_dps: Mapped[float | None] = mapped_column(Float)
    theta_rms_deg: Mapped[float | None] = mapped_column(Float)
    max_gap_deg: Mapped[float | None] = mapped_column(Float)
    max_gap_dps: Mapped[float | None] = mapped_column(Float)
    rom_deg: Mapped[float | None] = mapped_column(Float)
    travel_deg: Mapped[float | None] = mapped_column(Float)
    efficiency_index: Mapped[float | None] = mapped_column(Float)
    force_sensing_coefficient: Mapped[float | None] = mapped_column(Float)
    eta_e_pct: Mapped[float | None] = mapped_column(Float)
    eta_sys_pct: Mapped[float | None] = mapped_column(Float)
    metrics_error: Mapped[str | None] = mapped_column(Text)
    # The adapted difficulty the task ran at (adaptive phases only, SPEC §8); d and v
    # equal the parameters' band_width_deg and speed_dps (checked on ingest).
    difficulty_band_width_deg: Mapped[float | None] = mapped_column(Float)
    difficulty_speed_dps: Mapped[float | None] = mapped_column(Float)
    difficulty_peak_scale: Mapped[float | None] = mapped_column(Float)
    events: Mapped[list[dict[str, object]]] = mapped_column(JSON)
    body_sha256: Mapped[str] = mapped_column(String(64))
    received_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)

    @hybrid_property
    def scored(self) -> bool:
        """A *scored attempt*: a completed 'task' attempt (retries included; practice runs and
        aborted attempts are not). The one predicate behind every session mean and dashboard
        (docs/metrics.md, "Session score"): ``TaskAttempt.scored`` in a query, ``task.scored``
        on a loaded row — the same expression (``&`` is SQL AND on columns, logical AND on
        bools). A scored attempt without a value (too short to score) is skipped by the mean.
        """
        return (self.kind == "task") & (self.status == "completed")

    __table_args__ = (
        Index(
            "ix_task_attempts_session_order", "session_id", "phase_index", "task_index", "attempt"
        ),
        CheckConstraint("kind IN ('practice', 'task')", name="kind_known"),
        CheckConstraint("status IN ('completed', 'aborted')", name="status_known"),
    )


class TaskAdjustment(Base):
    """The adaptation step computed from one task's metrics (SPEC §8, [MIAO] Eq. 12–15).

    It set the next task's difficulty. The columns are the record's numbers for
    queries and exports; ``record`` is the whole training.adjustment.AdjustmentRecord
    (config, bounds, realised next task) as uploaded, so it can be re-computed
    offline (``python -m training adapt``). Inputs are SI, as in the record.
    """

    __tablename__ = "task_adjustments"

    task_id: Mapped[str] = mapped_column(
        ForeignKey("task_attempts.id", ondelete="CASCADE"), primary_key=True
    )
    record_version: Mapped[int] = mapped_column(Integer)
    band_error_rad: Mapped[float] = mapped_column(Float)
    velocity_error_rad_s: Mapped[float] = mapped_column(Float)
    input_score: Mapped[float] = mapped_column(Float)
    indicator_band_error: Mapped[float] = mapped_column(Float)
    indicator_velocity_error: Mapped[float] = mapped_column(Float)
    indicator_score_deficit: Mapped[float] = mapped_column(Float)
    contribution_band_error: Mapped[float] = mapped_column(Float)
    contribution_velocity_error: Mapped[float] = mapped_column(Float)
    contribution_score_deficit: Mapped[float] = mapped_column(Float)
    delta_k: Mapped[float] = mapped_column(Float)
    direction: Mapped[str] = mapped_column(String(16))
    before_band_width_deg: Mapped[float] = mapped_column(Float)
    before_speed_dps: Mapped[float] = mapped_column(Float)
    before_peak_scale: Mapped[float] = mapped_column(Float)
    after_band_width_deg: Mapped[float] = mapped_column(Float)
    after_speed_dps: Mapped[float] = mapped_column(Float)
    after_peak_scale: Mapped[float] = mapped_column(Float)
    clipped_at: Mapped[dict[str, str]] = mapped_column(JSON)
    record: Mapped[dict[str, object]] = mapped_column(JSON)

    __table_args__ = (
        CheckConstraint("direction IN ('easier', 'harder', 'unchanged')", name="direction_known"),
    )


class Recording(Base):
    """The task's samples at rest: a Parquet file (all channels, 1 kHz, units in the schema).

    The row holds what the file is; the bytes live in the content-addressed
    recording store (backend/recordings/store.py) under ``sha256``.
    """

    __tablename__ = "recordings"

    task_id: Mapped[str] = mapped_column(
        ForeignKey("task_attempts.id", ondelete="CASCADE"), primary_key=True
    )
    media_type: Mapped[str] = mapped_column(String(64))
    size_bytes: Mapped[int] = mapped_column(Integer)
    sha256: Mapped[str] = mapped_column(String(64), index=True)


class Assessment(Base):
    """A clinical assessment of a subject on one date (issue 8).

    Any of: Fugl-Meyer upper extremity (item scores of training/assessments.py, the
    motor total A–D computed from them, or a total alone for a paper record),
    Modified Ashworth grades per muscle group and side, free-form measures, and a
    range-of-motion measurement. The row is the current version; an edit first copies
    the row as it was into ``assessment_versions`` (issue 16 item 4), so no version is
    lost. The ROM history is derived from the current versions that carry a ROM.
    """

    __tablename__ = "assessments"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    subject_id: Mapped[int] = mapped_column(ForeignKey("subjects.id", ondelete="RESTRICT"))
    assessed_on: Mapped[date] = mapped_column(Date)
    timepoint: Mapped[str | None] = mapped_column(String(32))
    assessor: Mapped[str] = mapped_column(String(200))
    notes: Mapped[str | None] = mapped_column(Text)
    fma_total: Mapped[int | None] = mapped_column(Integer)
    fma_items: Mapped[dict[str, int] | None] = mapped_column(JSON)
    ashworth: Mapped[list[dict[str, object]]] = mapped_column(JSON)
    measures: Mapped[list[dict[str, object]]] = mapped_column(JSON)
    rom_left_min_deg: Mapped[float | None] = mapped_column(Float)
    rom_left_max_deg: Mapped[float | None] = mapped_column(Float)
    rom_right_min_deg: Mapped[float | None] = mapped_column(Float)
    rom_right_max_deg: Mapped[float | None] = mapped_column(Float)
    #: passive | active (measured on the rig) | goniometer; NULL: not recorded.
    rom_method: Mapped[str | None] = mapped_column(String(16))
    created_by_id: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)
    #: 1 when recorded, +1 at each edit; the earlier ones are in assessment_versions.
    version: Mapped[int] = mapped_column(Integer, default=1, server_default="1")
    updated_by_id: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"))
    updated_at: Mapped[datetime | None] = mapped_column(UTCDateTime())

    __table_args__ = (
        Index("ix_assessments_subject_date", "subject_id", "assessed_on"),
        CheckConstraint(
            "fma_total IS NULL OR (fma_total >= 0 AND fma_total <= 66)", name="fma_total_range"
        ),
    )


class AssessmentVersion(Base):
    """An earlier version of an assessment, copied as it was when an edit replaced it.

    ``content`` is the assessment as the API returned it then (AssessmentOut as JSON),
    so a version reads the same whatever later migrations do to the live table.
    Written once, never changed; removed only with its assessment.
    """

    __tablename__ = "assessment_versions"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    assessment_id: Mapped[int] = mapped_column(ForeignKey("assessments.id", ondelete="CASCADE"))
    version: Mapped[int] = mapped_column(Integer)
    content: Mapped[dict[str, object]] = mapped_column(JSON)
    superseded_by_id: Mapped[int | None] = mapped_column(
        ForeignKey("users.id", ondelete="SET NULL")
    )
    superseded_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)

    __table_args__ = (
        UniqueConstraint("assessment_id", "version", name="uq_assessment_versions_version"),
    )


#: Covering index for the dashboards' per-session aggregates (issue 8, bench/bench_dashboards.py):
#: the cohort query reads only these columns, never the wide rows with their JSON.
Index(
    "ix_task_attempts_scored_metrics",
    TaskAttempt.session_id,
    TaskAttempt.kind,
    TaskAttempt.status,
    TaskAttempt.mode,
    TaskAttempt.direction,
    TaskAttempt.pattern,
    *(getattr(TaskAttempt, key) for key in catalogue.dashboard_keys()),
)


def _guard_audit_table() -> None:
    from backend.db.audit_guard import install

    install(AuditEvent.__table__)  # type: ignore[arg-type]


_guard_audit_table()
