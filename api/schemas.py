"""Response models (inputs live in spec.py)."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Annotated, Any

from pydantic import AfterValidator, BaseModel, ConfigDict


def _utc(t: datetime) -> datetime:
    return t if t.tzinfo is not None else t.replace(tzinfo=UTC)


Timestamp = Annotated[datetime, AfterValidator(_utc)]
"""A time in UTC, with its zone (RFC 3339 ``date-time``): the store keeps naive UTC times."""


class StudyCreated(BaseModel):
    id: str
    status: str
    case_count: int
    url: str


class StudySummary(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: str
    name: str
    scenario: str
    status: str
    case_count: int
    tags: list[str]
    created_at: Timestamp
    finished_at: Timestamp | None


class StudiesPublic(BaseModel):
    data: list[StudySummary]
    count: int


class StudyPublic(StudySummary):
    swept: list[str]
    engine_version: str
    counts: dict[str, int]
    """Cases per status."""
    progress: float
    """Fraction finished [-]."""
    eta_s: float | None
    """Estimated time to finish [s] (None until a case has started)."""
    spec: dict[str, Any]


class CaseSummary(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: str
    study_id: str
    index: int
    status: str
    seed: int
    params: dict[str, Any]
    error: str | None
    attempts: int
    cached: bool
    wall_time_s: float | None
    """Engine wall time [s]."""
    particle_steps: float | None
    """Particles × time steps [-]."""


class CasesPublic(BaseModel):
    data: list[CaseSummary]
    count: int


class CasePublic(CaseSummary):
    scenario: str
    batch_key: str
    params_hash: str
    engine_version: str
    cached_from: str | None
    lease_owner: str | None
    heartbeat_at: Timestamp | None
    progress: float
    created_at: Timestamp
    started_at: Timestamp | None
    finished_at: Timestamp | None
    metrics: dict[str, Any]
    series: dict[str, dict[str, list]]


class Column(BaseModel):
    name: str
    unit: str
    header: str
    """CSV header: the name with its unit."""


class Table(BaseModel):
    study_id: str
    table: str
    """``cases`` (one row per case) or a series name such as ``stress_strain``."""
    columns: list[Column]
    rows: list[dict[str, Any]]


class CancelResult(BaseModel):
    id: str
    status: str
    cancelled: int


class RerunResult(BaseModel):
    id: str
    status: str
    requeued: int
    """Failed cases queued again."""


class DeleteResult(BaseModel):
    id: str
    deleted_cases: int


class ParamPublic(BaseModel):
    name: str
    default: Any
    unit: str
    doc: str
    type: str
    bounds: str
    choices: list | None
    low: float | None
    high: float | None


class ScenarioPublic(BaseModel):
    name: str
    description: str
    params: list[ParamPublic]
    series_columns: dict[str, list[str]]


class StoreState(BaseModel):
    state: str
    """ok, busy (a writer holds the lock: up), read-only or unavailable."""
    cause: str | None = None
    """Why it is not ok."""


class Health(BaseModel):
    status: str
    """ok, or unavailable (with a 503) when the store cannot be read or written."""
    engine_version: str
    database: str
    store: StoreState
    worker: dict[str, Any] | None


class DiagnosisCreated(BaseModel):
    id: str
    status: str
    links: dict[str, str]
    """self (this JSON), page (HTML), report (HTML), curves (CSV), measured (SI JSON)."""


class DiagnosisSummary(BaseModel):
    id: str
    status: str
    progress: float
    """Fraction of the analysis done [-]."""
    progress_message: str
    cause: str | None
    """The justified cause found (None: none, or not done yet)."""
    source: str
    device: str | None
    attempts: int
    created_at: Timestamp
    finished_at: Timestamp | None


class DiagnosesPublic(BaseModel):
    data: list[DiagnosisSummary]
    count: int


class DiagnosisPublic(DiagnosisSummary):
    engine_version: str
    measured_format: str
    options: dict[str, Any]
    result: dict[str, Any] | None
    """run_diagnosis's result (diagnosis.json), when done."""
    error: str | None
    """Why it failed, when failed."""
    report_error: str | None
    report_files: list[str]
    lease_owner: str | None
    heartbeat_at: Timestamp | None
    started_at: Timestamp | None
    updated_at: Timestamp
    wall_time_s: float | None
    """Wall time of the analysis [s]."""
    links: dict[str, str]
