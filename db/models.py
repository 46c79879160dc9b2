"""Tables: studies (with tags), cases (one simulation each, with its lease) and results;
diagnoses (one measured-data analysis each, with its lease) and their report files.

Times are UTC. Curves and tables are stored as compact JSON (``{column: [values]}``);
column names carry their units, as the engine returns them.
"""

from __future__ import annotations

import enum
from datetime import UTC, datetime

from sqlalchemy import JSON, Boolean, DateTime, Float, ForeignKey, Index, Integer, LargeBinary, String, Text
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship


def utcnow() -> datetime:
    return datetime.now(UTC).replace(tzinfo=None)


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


class DiagnosisStatus(str, enum.Enum):
    queued = "queued"
    running = "running"
    done = "done"
    failed = "failed"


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
    cases: Mapped[list[Case]] = relationship(
        back_populates="study", cascade="all, delete-orphan", order_by="Case.index"
    )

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


class Diagnosis(Base):
    """One diagnosis: measured curves and options in, one JSON result (and a report) out.

    Claimed and leased like a case (``lease_owner``, ``claim_token``, ``heartbeat_at``,
    ``attempts``), but one row is one long job: the worker writes its progress here.
    """

    __tablename__ = "diagnoses"
    __table_args__ = (Index("ix_diagnoses_claim", "status", "created_at"),)

    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    status: Mapped[str] = mapped_column(String(16), default=DiagnosisStatus.queued.value)
    options: Mapped[dict] = mapped_column(JSON)
    """The validated options (``DiagnosisOptions.to_json()``: defaults filled in, SI bounds)."""
    measured: Mapped[dict] = mapped_column(JSON, deferred=True)
    """The measured curves in SI units (``MeasuredSet.to_json()``), for display and download."""
    measured_format: Mapped[str] = mapped_column(String(8))
    """``csv`` or ``json``: how ``measured_text`` is parsed."""
    measured_text: Mapped[str] = mapped_column(Text, deferred=True)
    """The upload as received; the worker parses it again with the same parser (exact round trip)."""
    measured_source: Mapped[str] = mapped_column(String(200), default="")
    """Name of the upload (a file name), for messages and the report."""
    device: Mapped[str | None] = mapped_column(String(16), nullable=True)
    """Device asked for (``cpu``, ``cuda``, ``cuda:N``); None: any worker."""
    engine_version: Mapped[str] = mapped_column(String(32))
    result: Mapped[dict | None] = mapped_column(JSON, nullable=True, deferred=True)
    """``run_diagnosis``'s result (diagnosis.json's content), when done."""
    cause: Mapped[str | None] = mapped_column(String(200), nullable=True)
    """The result's ``cause`` (None: none justified), copied out for lists without loading the result."""
    error: Mapped[str | None] = mapped_column(Text, nullable=True)
    report_error: Mapped[str | None] = mapped_column(Text, nullable=True)
    """Why the report could not be written (the result is kept all the same)."""
    progress: Mapped[float] = mapped_column(Float, default=0.0)
    """Fraction of the analysis done [-], from the engine's progress reports."""
    progress_message: Mapped[str] = mapped_column(String(500), default="")
    lease_owner: Mapped[str | None] = mapped_column(String(120), nullable=True)
    claim_token: Mapped[str | None] = mapped_column(String(32), nullable=True, index=True)
    heartbeat_at: Mapped[datetime | None] = mapped_column(DateTime, nullable=True)
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    wall_time_s: Mapped[float | None] = mapped_column(Float, nullable=True)
    """Wall time of the analysis [s]."""
    created_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow, index=True)
    updated_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow, onupdate=utcnow)
    started_at: Mapped[datetime | None] = mapped_column(DateTime, nullable=True)
    finished_at: Mapped[datetime | None] = mapped_column(DateTime, nullable=True)

    files: Mapped[list[DiagnosisFile]] = relationship(
        cascade="all, delete-orphan", order_by="DiagnosisFile.name", lazy="selectin"
    )


class DiagnosisFile(Base):
    """One file written by ``write_report`` (report.md, its plots, diagnosis.json), stored as bytes."""

    __tablename__ = "diagnosis_files"

    diagnosis_id: Mapped[str] = mapped_column(ForeignKey("diagnoses.id", ondelete="CASCADE"), primary_key=True)
    name: Mapped[str] = mapped_column(String(200), primary_key=True)
    """Path relative to the report folder (``report.md``, ``fit.png``)."""
    media_type: Mapped[str] = mapped_column(String(64))
    size: Mapped[int] = mapped_column(Integer)
    content: Mapped[bytes] = mapped_column(LargeBinary, deferred=True)
