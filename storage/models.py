"""Database models: studies, cases, their attempts, and prepared specimens.

A case's parameters define it (and its hash); what changes while it runs
(state, progress, attempts, result file) lives beside them.
"""

from __future__ import annotations

from datetime import datetime, timezone
from typing import Any

from sqlalchemy import JSON, Boolean, DateTime, Float, ForeignKey, Index, Integer, String, Text, UniqueConstraint
from sqlalchemy.ext.compiler import compiles
from sqlalchemy.orm import DeclarativeBase, Mapped, Session, mapped_column, relationship
from sqlalchemy.sql.expression import FunctionElement, select
from sqlalchemy.types import TypeDecorator

LAYOUT_VERSION = 1
CASE_STATES = ("queued", "preparing", "running", "done", "failed", "cancelled")
FINISHED = ("done", "failed", "cancelled")


def utcnow() -> datetime:
    return datetime.now(timezone.utc)


class UTCDateTime(TypeDecorator):
    """Timestamps in UTC, timezone-aware on every backend (SQLite forgets the zone)."""

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value, dialect):
        return value.astimezone(timezone.utc) if value is not None and value.tzinfo else value

    def process_result_value(self, value, dialect):
        if value is not None and value.tzinfo is None:
            return value.replace(tzinfo=timezone.utc)
        return value


class db_now(FunctionElement):
    """The database's clock, in UTC: what heartbeats, staleness and a study's version are measured
    by, so that they do not depend on the hosts' clocks agreeing (docs/cluster.md, "Clocks")."""

    type = UTCDateTime()
    inherit_cache = True
    name = "db_now"


@compiles(db_now)
def _db_now(element, compiler, **kw) -> str:
    return "CURRENT_TIMESTAMP"


@compiles(db_now, "postgresql")
def _db_now_postgresql(element, compiler, **kw) -> str:
    return "statement_timestamp()"  # the statement's time, not its transaction's


@compiles(db_now, "sqlite")
def _db_now_sqlite(element, compiler, **kw) -> str:
    return "strftime('%Y-%m-%d %H:%M:%f', 'now')"  # CURRENT_TIMESTAMP has whole seconds only


def db_clock(session: Session) -> datetime:
    """The database's time now."""
    return session.scalar(select(db_now()))


class Base(DeclarativeBase):
    type_annotation_map = {dict[str, Any]: JSON, list[Any]: JSON, datetime: UTCDateTime}


class Study(Base):
    __tablename__ = "studies"

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200), index=True)
    kind: Mapped[str] = mapped_column(String(40), index=True)
    spec: Mapped[dict[str, Any]]
    swept: Mapped[list[Any]]
    priority: Mapped[int] = mapped_column(default=0)
    created_at: Mapped[datetime] = mapped_column(default=utcnow, index=True)
    cancel_requested: Mapped[bool] = mapped_column(Boolean, default=False)
    dataset_key: Mapped[str | None] = mapped_column(String(64), default=None)
    # a calibration's own state (running, done, failed, cancelled); None for a sweep, whose state is its cases'
    calibration_state: Mapped[str | None] = mapped_column(String(16), default=None, index=True)
    # what the calibration's optimiser last said beside its trials: parameter importance, why it failed
    calibration_info: Mapped[dict[str, Any] | None] = mapped_column(JSON(none_as_null=True), default=None)

    cases: Mapped[list[Case]] = relationship(back_populates="study", order_by="Case.id")
    trials: Mapped[list[Trial]] = relationship(back_populates="study", order_by="Trial.number")


class Trial(Base):
    """One trial of a calibration: the free parameters' values the optimiser proposed, run as one case
    per target (those cases carry its number in their point), and the misfit they scored."""

    __tablename__ = "trials"
    __mapper_args__ = {"eager_defaults": True}  # its db_now() times read back at the flush

    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id"), index=True)
    number: Mapped[int]  # 0, 1, ... in the order proposed
    params: Mapped[dict[str, Any]]  # the free parameters' values
    state: Mapped[str] = mapped_column(String(16), default="running")  # running|done|failed|cancelled
    misfit: Mapped[float | None] = mapped_column(Float, default=None)
    parts: Mapped[list[Any]] = mapped_column(default=list)  # per target: each matched quantity's misfit
    reason: Mapped[str | None] = mapped_column(Text, default=None)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(default=db_now(), onupdate=db_now())

    study: Mapped[Study] = relationship(back_populates="trials")

    # two workers proposing at once cannot both store trial N
    __table_args__ = (UniqueConstraint("study_id", "number", name="uq_trials_study_number"),)


class Specimen(Base):
    """A prepared specimen (triaxial) or deposited layer (impact), shared by cases."""

    __tablename__ = "specimens"

    id: Mapped[str] = mapped_column(String(64), primary_key=True)  # the specimen hash
    kind: Mapped[str] = mapped_column(String(40))
    params: Mapped[dict[str, Any]]
    state: Mapped[str] = mapped_column(String(16), default="pending")  # pending|preparing|ready|failed
    path: Mapped[str | None] = mapped_column(Text, default=None)  # relative to the data directory
    checksum: Mapped[str | None] = mapped_column(String(64), default=None)
    info: Mapped[dict[str, Any]] = mapped_column(default=dict)
    reason: Mapped[str | None] = mapped_column(Text, default=None)
    worker: Mapped[str | None] = mapped_column(String(200), default=None)
    heartbeat_at: Mapped[datetime | None] = mapped_column(default=None)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class Case(Base):
    __tablename__ = "cases"
    __mapper_args__ = {"eager_defaults": True}  # its db_now() times read back at the flush

    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id"), index=True)
    kind: Mapped[str] = mapped_column(String(40))
    hash: Mapped[str] = mapped_column(String(64), index=True)
    params: Mapped[dict[str, Any]]
    point: Mapped[dict[str, Any]]  # the swept values of this case
    state: Mapped[str] = mapped_column(String(16), default="queued", index=True)
    progress: Mapped[float] = mapped_column(Float, default=0.0)
    status: Mapped[dict[str, Any]] = mapped_column(default=dict)  # iteration, time, eta, phase
    specimen_id: Mapped[str | None] = mapped_column(ForeignKey("specimens.id"), default=None)
    cache_hit: Mapped[bool] = mapped_column(Boolean, default=False)
    source_case_id: Mapped[int | None] = mapped_column(Integer, default=None)
    summary: Mapped[dict[str, Any]] = mapped_column(default=dict)
    result_path: Mapped[str | None] = mapped_column(Text, default=None)  # relative to the data directory
    checksum: Mapped[str | None] = mapped_column(String(64), default=None)
    reason: Mapped[str | None] = mapped_column(Text, default=None)
    priority: Mapped[int] = mapped_column(default=0)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(default=db_now(), onupdate=db_now())

    study: Mapped[Study] = relationship(back_populates="cases")
    attempts: Mapped[list[Attempt]] = relationship(back_populates="case", order_by="Attempt.number")

    # a study's version (storage.studies.study_version) is read off this index alone
    __table_args__ = (Index("ix_cases_study_updated", "study_id", "updated_at"),)


class Attempt(Base):
    """One try at running a case: who ran it, when, and how it ended."""

    __tablename__ = "attempts"
    __mapper_args__ = {"eager_defaults": True}  # its db_now() times read back at the flush

    id: Mapped[int] = mapped_column(primary_key=True)
    case_id: Mapped[int] = mapped_column(ForeignKey("cases.id"), index=True)
    number: Mapped[int]
    worker: Mapped[str | None] = mapped_column(String(200), default=None)
    started_at: Mapped[datetime] = mapped_column(default=db_now())
    heartbeat_at: Mapped[datetime] = mapped_column(default=db_now())
    ended_at: Mapped[datetime | None] = mapped_column(default=None)
    # running|done|failed|cancelled|lost (its worker stopped beating)|interrupted (its worker stopped)
    # |timed_out (stopped at case_time_limit_s)
    outcome: Mapped[str] = mapped_column(String(16), default="running")
    reason: Mapped[str | None] = mapped_column(Text, default=None)
    log_path: Mapped[str | None] = mapped_column(Text, default=None)
    # where the run resumed from (the child's resumed_from: at, iteration, time, fraction), None from 0
    resumed_from: Mapped[dict[str, Any] | None] = mapped_column(JSON(none_as_null=True), default=None)
    # the newest checkpoint it wrote (iteration, time, fraction): where a next attempt resumes
    checkpoint: Mapped[dict[str, Any] | None] = mapped_column(JSON(none_as_null=True), default=None)

    case: Mapped[Case] = relationship(back_populates="attempts")

    # a sweep reads the running attempts, and their beats, off this index alone
    __table_args__ = (Index("ix_attempts_outcome_heartbeat", "outcome", "heartbeat_at"),)
