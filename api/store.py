"""Study and case bookkeeping on top of db/: create, count, summarise, cancel; diagnoses are created here too."""

from __future__ import annotations

import uuid
from datetime import datetime

from sqlalchemy import func, select, update
from sqlalchemy.orm import Session

from db.models import FINISHED, Case, CaseStatus, Diagnosis, DiagnosisStatus, Study, StudyStatus, StudyTag, utcnow

from .spec import CaseSpec, StudySpec


def new_id(prefix: str) -> str:
    return prefix + uuid.uuid4().hex[:12]


def create_study(session: Session, spec: StudySpec, scenario, cases: list[CaseSpec], engine_version: str) -> Study:
    """Store a validated study and its queued cases in one transaction."""
    from engine.scenarios import params_hash

    study = Study(
        id=new_id("s"),
        name=spec.name,
        scenario=spec.scenario,
        status=StudyStatus.queued.value,
        spec=spec.model_dump(),
        swept=list(spec.sweep),
        case_count=len(cases),
        engine_version=engine_version,
        tags=[StudyTag(tag=t) for t in dict.fromkeys(spec.tags)],
    )
    now = utcnow()
    for i, c in enumerate(cases):
        study.cases.append(Case(
            id=f"{study.id}-{i:04d}",
            index=i,
            scenario=spec.scenario,
            params=c.params,
            seed=c.seed,
            batch_key=str(scenario.batch_key(c.params)),
            params_hash=params_hash(spec.scenario, c.params, c.seed, engine_version),
            engine_version=engine_version,
            status=CaseStatus.queued.value,
            created_at=now,
        ))
    session.add(study)
    session.commit()
    return study


def create_diagnosis(session: Session, *, options: dict, measured: dict, fmt: str, text: str, source: str,
                     device: str | None, engine_version: str) -> Diagnosis:
    """Store a checked diagnosis, queued (options and measured curves as JSON, the upload as received)."""
    d = Diagnosis(id=new_id("d"), status=DiagnosisStatus.queued.value, options=options, measured=measured,
                  measured_format=fmt, measured_text=text, measured_source=source[:200], device=device,
                  engine_version=engine_version, created_at=utcnow())
    session.add(d)
    session.commit()
    return d


def case_counts(session: Session, study_id: str) -> dict[str, int]:
    rows = session.execute(
        select(Case.status, func.count()).where(Case.study_id == study_id).group_by(Case.status)
    ).all()
    counts = {s.value: 0 for s in CaseStatus}
    counts.update({status: n for status, n in rows})
    return counts


def study_status_from(counts: dict[str, int]) -> str:
    total = sum(counts.values())
    if counts["queued"] + counts["running"] == 0:
        if counts["cancelled"]:
            return StudyStatus.cancelled.value
        return StudyStatus.failed.value if counts["failed"] else StudyStatus.done.value
    if counts["running"] or counts["done"] + counts["failed"] > 0:
        return StudyStatus.running.value
    return StudyStatus.queued.value if total else StudyStatus.done.value


def refresh_study_status(session: Session, study_ids) -> None:
    """Recompute the stored status of these studies from their cases (caller commits).

    The study row is locked first (PostgreSQL; SQLite has one writer anyway), so two workers
    finishing cases of one study at once count each other's committed cases, not a stale view.
    Studies are locked in id order, so concurrent callers cannot deadlock.
    """
    for sid in sorted(set(study_ids)):
        session.execute(select(Study.id).where(Study.id == sid).with_for_update())
        counts = case_counts(session, sid)
        status = study_status_from(counts)
        values = {"status": status}
        if status in (StudyStatus.done.value, StudyStatus.failed.value, StudyStatus.cancelled.value):
            values["finished_at"] = utcnow()
        session.execute(update(Study).where(Study.id == sid, Study.status != status).values(**values))


def progress_and_eta(session: Session, study: Study, counts: dict[str, int]) -> tuple[float, float | None]:
    """Fraction of cases finished [-] (running cases count by their batch progress) and ETA [s]."""
    total = max(study.case_count, 1)
    running_progress = session.scalar(
        select(func.coalesce(func.sum(Case.progress), 0.0)).where(Case.study_id == study.id, Case.status == "running")
    ) or 0.0
    finished = sum(counts[s] for s in FINISHED)
    fraction = min(1.0, (finished + float(running_progress)) / total)
    if fraction >= 1.0 or counts["queued"] + counts["running"] == 0:
        return 1.0, 0.0
    started = session.scalar(select(func.min(Case.started_at)).where(Case.study_id == study.id))
    if started is None or fraction <= 0:
        return fraction, None
    elapsed = (utcnow() - started).total_seconds()
    return fraction, elapsed * (1 - fraction) / fraction


def cancel_study(session: Session, study: Study) -> int:
    """Cancel the study's queued cases (running batches finish); returns how many were cancelled."""
    n = session.execute(
        update(Case)
        .where(Case.study_id == study.id, Case.status == CaseStatus.queued.value)
        .values(status=CaseStatus.cancelled.value, error="cancelled by request", finished_at=utcnow())
    ).rowcount
    refresh_study_status(session, [study.id])
    session.commit()
    return n


def as_naive_utc(t: datetime | None) -> str | None:
    return None if t is None else t.isoformat() + "Z"
