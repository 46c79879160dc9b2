"""Tables: studies (with tags), cases (one simulation each, with its lease) and results.

Times are UTC. Curves and tables are stored as compact JSON (``{column: [values]}``);
column names carry their units, as the engine returns them.
"""

from __future__ import annotations

import enum
from datetime import datetime, timezone

from sqlalchemy import JSON, Boolean, DateTime, Float, ForeignKey, Index, Integer, String, Text
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship


def utcnow() -> datetime:
    return datetime.now(timezone.utc).replace(tzinfo=None)


class CaseStatus(str, enum.Enum):
    queued = "queued"
    running = "running"
    done = "done"
    failed = "failed"
    cancelled = "cancelled"


FINISHED = (CaseStatus.done.value, CaseStatus.failed.value, CaseStatus.cancelled.value)


class StudyStatus(str, enum.Enum):
    queued = "queued"
    running = "running"
    done = "done"  # every case done
    failed = "failed"  # finished, at least one case failed
    cancelled = "cancelled"


class Base(DeclarativeBase):
    pass


class Study(Base):
    __tablename__ = "studies"

    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    name: Mapped[str] = mapped_column(String(200), default="")
    scenario: Mapped[str] = mapped_column(String(64), index=True)
    status: Mapped[str] = mapped_column(String(16), index=True, default=StudyStatus.queued.value)
    spec: Mapped[dict] = mapped_column(JSON)
    """The submitted spec, as validated (for resubmission and display)."""
    swept: Mapped[list] = mapped_column(JSON, default=list)
    """Names of the swept parameters, in spec order."""
    case_count: Mapped[int] = mapped_column(Integer)
    engine_version: Mapped[str] = mapped_column(String(32))
    created_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow, index=True)
    finished_at: Mapped[datetime | None] = mapped_column(DateTime, nullable=True)

    tags: Mapped[list[StudyTag]] = relationship(cascade="all, delete-orphan", lazy="selectin")
    cases: Mapped[list[Case]] = relationship(back_populates="study", cascade="all, delete-orphan", order_by="Case.index")

    @property
    def tag_names(self) -> list[str]:
        return [t.tag for t in self.tags]


class StudyTag(Base):
    __tablename__ = "study_tags"

    study_id: Mapped[str] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"), primary_key=True)
    tag: Mapped[str] = mapped_column(String(64), primary_key=True, index=True)


class Case(Base):
    __tablename__ = "cases"
    __table_args__ = (
        Index("ix_cases_claim", "status", "scenario", "batch_key", "created_at"),
        Index("ix_cases_study_status", "study_id", "status"),
    )

    id: Mapped[str] = mapped_column(String(40), primary_key=True)
    study_id: Mapped[str] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"))
    index: Mapped[int] = mapped_column(Integer)
    """Position in the study's expansion (0-based)."""
    scenario: Mapped[str] = mapped_column(String(64))
    params: Mapped[dict] = mapped_column(JSON)
    """Full validated parameter dict (SI units)."""
    seed: Mapped[int] = mapped_column(Integer)
    batch_key: Mapped[str] = mapped_column(String(200))
    params_hash: Mapped[str] = mapped_column(String(64), index=True)
    engine_version: Mapped[str] = mapped_column(String(32))
    status: Mapped[str] = mapped_column(String(16), default=CaseStatus.queued.value)
    lease_owner: Mapped[str | None] = mapped_column(String(120), nullable=True)
    claim_token: Mapped[str | None] = mapped_column(String(32), nullable=True, index=True)
    heartbeat_at: Mapped[datetime | None] = mapped_column(DateTime, nullable=True)
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    progress: Mapped[float] = mapped_column(Float, default=0.0)
    """Fraction of the case's batch completed [-], from the engine's progress reports."""
    error: Mapped[str | None] = mapped_column(Text, nullable=True)
    cached: Mapped[bool] = mapped_column(Boolean, default=False)
    """True when the result was copied from an identical earlier case instead of run."""
    cached_from: Mapped[str | None] = mapped_column(String(40), nullable=True)
    wall_time_s: Mapped[float | None] = mapped_column(Float, nullable=True)
    """Engine wall time [s]: the metric ``wall_time_s`` if reported, else the batch's."""
    particle_steps: Mapped[float | None] = mapped_column(Float, nullable=True)
    """Particles × time steps simulated [-], from the metric ``particle_steps``."""
    created_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column(DateTime, nullable=True)
    finished_at: Mapped[datetime | None] = mapped_column(DateTime, nullable=True)

    study: Mapped[Study] = relationship(back_populates="cases")
    result: Mapped[Result | None] = relationship(cascade="all, delete-orphan", uselist=False, lazy="joined")


class Result(Base):
    __tablename__ = "results"

    case_id: Mapped[str] = mapped_column(ForeignKey("cases.id", ondelete="CASCADE"), primary_key=True)
    metrics: Mapped[dict] = mapped_column(JSON, default=dict)
    """Scalars; names carry units (``modulus_Pa``)."""
    series: Mapped[dict] = mapped_column(JSON, default=dict, deferred=True)
    """Named tables ``{name: {column: [values]}}`` (deferred: loaded only when asked for)."""
    created_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)
