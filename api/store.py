"""Study and case bookkeeping on top of db/: create, count, summarise, cancel; diagnoses are created here too."""

from __future__ import annotations

import uuid
from datetime import datetime
from typing import Any, cast

from sqlalchemy import delete, func, select, update
from sqlalchemy.engine import CursorResult
from sqlalchemy.engine import Result as SqlResult
from sqlalchemy.orm import Session

from gelsweep.db.models import (
    FINISHED,
    Case,
    CaseStatus,
    Diagnosis,
    DiagnosisStatus,
    Study,
    StudyStatus,
    StudyTag,
    utcnow,
)

from .spec import CaseSpec, StudySpec


def rowcount(result: SqlResult[Any]) -> int:
    """Rows an UPDATE or DELETE matched: session.execute returns a CursorResult for these, typed as Result."""
    return cast(CursorResult[Any], result).rowcount


def new_id(prefix: str) -> str:
    return prefix + uuid.uuid4().hex[:12]


def create_study(session: Session, spec: StudySpec, scenario, cases: list[CaseSpec], engine_version: str) -> Study:
    """Store a validated study and its queued cases in one transaction."""
    from gelsweep.engine.scenarios import params_hash

    from .snapshots import batch_key, case_hash

    every = spec.snapshots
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
        study.cases.append(
            Case(
                id=f"{study.id}-{i:04d}",
                index=i,
                scenario=spec.scenario,
                params=c.params,
                seed=c.seed,
                batch_key=batch_key(str(scenario.batch_key(c.params)), every),
                params_hash=case_hash(params_hash(spec.scenario, c.params, c.seed, engine_version), every),
                engine_version=engine_version,
                status=CaseStatus.queued.value,
                created_at=now,
            )
        )
    session.add(study)
    session.commit()
    return study


def create_diagnosis(
    session: Session,
    *,
    options: dict,
    measured: dict,
    fmt: str,
    text: str,
    source: str,
    device: str | None,
    engine_version: str,
) -> Diagnosis:
    """Store a checked diagnosis, queued (options and measured curves as JSON, the upload as received)."""
    d = Diagnosis(
        id=new_id("d"),
        status=DiagnosisStatus.queued.value,
        options=options,
        measured=measured,
        measured_format=fmt,
        measured_text=text,
        measured_source=source[:200],
        device=device,
        engine_version=engine_version,
        created_at=utcnow(),
    )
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
        values: dict[str, Any] = {"status": status}
        if status in (StudyStatus.done.value, StudyStatus.failed.value, StudyStatus.cancelled.value):
            values["finished_at"] = utcnow()
        session.execute(update(Study).where(Study.id == sid, Study.status != status).values(**values))


def progress_and_eta(session: Session, study: Study, counts: dict[str, int]) -> tuple[float, float | None]:
    """Fraction of cases finished [-] (running cases count by their batch progress) and ETA [s]."""
    total = max(study.case_count, 1)
    running_progress = (
        session.scalar(
            select(func.coalesce(func.sum(Case.progress), 0.0)).where(
                Case.study_id == study.id, Case.status == "running"
            )
        )
        or 0.0
    )
    finished = sum(counts[s] for s in FINISHED)
    fraction = min(1.0, (finished + float(running_progress)) / total)
    if fraction >= 1.0 or counts["queued"] + counts["running"] == 0:
        return 1.0, 0.0
    started = session.scalar(select(func.min(Case.started_at)).where(Case.study_id == study.id))
    if started is None or fraction <= 0:
        return fraction, None
    elapsed = (utcnow() - started).total_seconds()
    return fraction, elapsed * (1 - fraction) / fraction


CANCELLED_QUEUED = "cancelled by request"
CANCELLED_RUNNING = "cancelled by request while running (its result is dropped)"


def cancel_study(session: Session, study: Study) -> int:
    """Cancel the study's queued and running cases; returns how many were cancelled.

    A running case is dropped, not waited for: its lease (``claim_token``) is cleared, so the
    worker's heartbeat, result write, release and re-queue, which all match on the lease,
    leave it alone and its result is discarded when the batch ends. The batch itself runs
    on (it may hold other studies' cases); the study is ``cancelled`` at once.
    """
    now = utcnow()
    n = 0
    for status, why in ((CaseStatus.queued.value, CANCELLED_QUEUED), (CaseStatus.running.value, CANCELLED_RUNNING)):
        n += rowcount(
            session.execute(
                update(Case)
                .where(Case.study_id == study.id, Case.status == status)
                .values(
                    status=CaseStatus.cancelled.value, error=why, finished_at=now, lease_owner=None, claim_token=None
                )
            )
        )
    refresh_study_status(session, [study.id])
    session.commit()
    return n


def rerun_failed(session: Session, study: Study) -> int:
    """Queue the study's failed cases again (attempts reset, their partial results deleted); returns how many."""
    from gelsweep.db.models import Result

    ids = session.scalars(
        select(Case.id).where(Case.study_id == study.id, Case.status == CaseStatus.failed.value)
    ).all()
    if not ids:
        return 0
    session.execute(delete(Result).where(Result.case_id.in_(ids)))
    session.execute(
        update(Case)
        .where(Case.id.in_(ids), Case.status == CaseStatus.failed.value)
        .values(
            status=CaseStatus.queued.value,
            error=None,
            attempts=0,
            progress=0.0,
            started_at=None,
            finished_at=None,
            lease_owner=None,
            claim_token=None,
            heartbeat_at=None,
            cached=False,
            cached_from=None,
            wall_time_s=None,
            particle_steps=None,
        )
    )
    session.execute(update(Study).where(Study.id == study.id).values(finished_at=None))
    refresh_study_status(session, [study.id])
    session.commit()
    return len(ids)


def delete_study(session: Session, study: Study) -> int:
    """Delete the study, its tags, cases and results in one transaction; returns the number of cases.

    Explicit deletes rather than the ORM cascade: SQLite does not enforce the foreign keys'
    ON DELETE unless asked, and loading every case to delete it costs a query each. A case
    of it still running on a worker is simply gone: the worker's writes match no row.
    """
    from gelsweep.db.models import Result

    cases = select(Case.id).where(Case.study_id == study.id)
    n = session.scalar(select(func.count()).select_from(cases.subquery())) or 0
    session.execute(delete(Result).where(Result.case_id.in_(cases)))
    session.execute(delete(Case).where(Case.study_id == study.id))
    session.execute(delete(StudyTag).where(StudyTag.study_id == study.id))
    session.execute(delete(Study).where(Study.id == study.id))
    session.commit()
    return n


def as_naive_utc(t: datetime | None) -> str | None:
    return None if t is None else t.isoformat() + "Z"
