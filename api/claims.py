"""The store side of the work queue: leases, claims, the result cache, and writing results.

Diagnoses (one row, one long job) are claimed with the same rules, at the end of this module:
a worker takes one when it finds no case to run.

Each step is a small function of a Session, so the claim can use PostgreSQL's
``FOR UPDATE SKIP LOCKED`` (it does when the dialect is postgresql) without touching the
rest. On SQLite there is one writer; the claim's conditional UPDATE
(``WHERE status = 'queued'``) makes a double claim impossible there too.
"""

from __future__ import annotations

import logging
import os
import uuid
from datetime import timedelta

from sqlalchemy import and_, delete, or_, select, update
from sqlalchemy.orm import Session, undefer

from gelsweep.db.models import Case, CaseStatus, Diagnosis, DiagnosisFile, DiagnosisStatus, Result, utcnow
from gelsweep.engine.jsonsafe import plain

from .store import refresh_study_status, rowcount

log = logging.getLogger("gelsweep.worker")


def _fail_spent_else_requeue(
    session: Session, model, where, max_attempts: int, failed: dict, queued: dict
) -> tuple[int, int]:
    """Rows of ``model`` matching ``where`` leave their lease: those that have had ``max_attempts``
    fail (``failed`` values), the rest go back to the queue (``queued``). Returns (re-queued,
    failed); the caller commits."""
    released = {"lease_owner": None, "claim_token": None}
    n_failed = rowcount(
        session.execute(update(model).where(where, model.attempts >= max_attempts).values(**failed, **released))
    )
    n_queued = rowcount(session.execute(update(model).where(where).values(**queued, **released)))
    return n_queued, n_failed


def _held(diagnosis_id: str, token: str):
    """Diagnosis ``diagnosis_id`` while it runs under the claim ``token`` (not after another worker reclaimed it)."""
    return and_(
        Diagnosis.id == diagnosis_id, Diagnosis.claim_token == token, Diagnosis.status == DiagnosisStatus.running.value
    )


def _diagnosis_failed(now, error: str, **more) -> dict:
    """The values of a diagnosis that failed at ``now`` with ``error``."""
    return dict(status=DiagnosisStatus.failed.value, error=error, finished_at=now, updated_at=now, **more)


def _diagnosis_queued(now, message: str, **more) -> dict:
    """The values of a diagnosis back in the queue at ``now``; ``message`` says why on its page."""
    return dict(status=DiagnosisStatus.queued.value, progress=0.0, progress_message=message, updated_at=now, **more)


def requeue_expired(session: Session, lease_s: float, max_attempts: int) -> int:
    """Return running cases whose heartbeat is older than ``lease_s`` to the queue (or fail them)."""
    cutoff = utcnow() - timedelta(seconds=lease_s)
    stale = or_(Case.heartbeat_at.is_(None), Case.heartbeat_at < cutoff)
    running = and_(Case.status == CaseStatus.running.value, stale)
    study_ids = session.scalars(select(Case.study_id).where(running).distinct()).all()
    if not study_ids:
        return 0
    n, failed = _fail_spent_else_requeue(
        session,
        Case,
        running,
        max_attempts,
        failed=dict(
            status=CaseStatus.failed.value,
            error=f"lease expired {max_attempts} times (worker lost)",
            finished_at=utcnow(),
        ),
        queued=dict(status=CaseStatus.queued.value, progress=0.0),
    )
    refresh_study_status(session, study_ids)
    session.commit()
    if n or failed:
        log.warning("re-queued %d cases with expired leases, failed %d", n, failed)
    return n


def requeue_orphans(session: Session, worker_id: str) -> int:
    """At start-up: re-queue running cases whose owner is this worker id (a previous life of this
    process) or a dead process on this host (``host:pid`` ids), without waiting for their lease."""
    owners = session.scalars(select(Case.lease_owner).where(Case.status == CaseStatus.running.value).distinct()).all()
    orphans = _orphaned(owners, worker_id)
    if not orphans:
        return 0
    study_ids = session.scalars(select(Case.study_id).where(Case.lease_owner.in_(orphans)).distinct()).all()
    n = rowcount(
        session.execute(
            update(Case)
            .where(Case.status == CaseStatus.running.value, Case.lease_owner.in_(orphans))
            .values(status=CaseStatus.queued.value, lease_owner=None, claim_token=None, progress=0.0)
        )
    )
    refresh_study_status(session, study_ids)
    session.commit()
    log.warning("re-queued %d cases left running by %s", n, ", ".join(orphans))
    return n


def _orphaned(owners, worker_id: str) -> list[str]:
    """The lease owners that are this worker id or a dead process on this host."""
    host = worker_id.rsplit(":", 1)[0]
    return [o for o in owners if o and (o == worker_id or (o.rsplit(":", 1)[0] == host and not _pid_alive(o)))]


def _pid_alive(owner: str) -> bool:
    try:
        pid = int(owner.rsplit(":", 1)[1])
    except (IndexError, ValueError):
        return True  # not a host:pid id: leave it to the lease
    if pid == os.getpid():
        return False  # our own pid, but not our batch: a previous process that had it
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _claimed(model, running: str, owner: str, token: str, now) -> dict:
    """The values of a row of ``model`` (a case or a diagnosis) that ``owner`` claims at ``now``."""
    return dict(
        status=running,
        lease_owner=owner,
        claim_token=token,
        heartbeat_at=now,
        started_at=now,
        attempts=model.attempts + 1,
        progress=0.0,
    )


def claim_batch(session: Session, owner: str, limit: int, tries: int = 5) -> list[Case]:
    """Claim up to ``limit`` queued cases sharing the oldest case's scenario and batch key.

    Another worker may claim the same candidates between our read and our update; the
    update then changes nothing (``WHERE status = 'queued'``) and we try the next ones.
    """
    for _ in range(tries):
        first = session.execute(
            select(Case.scenario, Case.batch_key)
            .where(Case.status == CaseStatus.queued.value)
            .order_by(Case.created_at, Case.id)
            .limit(1)
        ).first()
        if first is None:
            session.rollback()
            return []
        candidates = (
            select(Case.id)
            .where(
                Case.status == CaseStatus.queued.value,
                Case.scenario == first.scenario,
                Case.batch_key == first.batch_key,
            )
            .order_by(Case.created_at, Case.id)
            .limit(limit)
        )
        if session.get_bind().dialect.name == "postgresql":
            candidates = candidates.with_for_update(skip_locked=True)
        ids = session.scalars(candidates).all()
        token = uuid.uuid4().hex
        now = utcnow()
        session.execute(
            update(Case)
            .where(Case.id.in_(ids), Case.status == CaseStatus.queued.value)
            .values(**_claimed(Case, CaseStatus.running.value, owner, token, now)),
            execution_options={"synchronize_session": False},
        )
        cases = session.scalars(select(Case).where(Case.claim_token == token).order_by(Case.index)).all()
        refresh_study_status(session, {c.study_id for c in cases})
        session.commit()
        if cases:
            return list(cases)
    return []


def serve_from_cache(
    session: Session, cases: list[Case], token: str, snapshots=None, wants_snapshots: frozenset[str] = frozenset()
) -> list[Case]:
    """Finish the cases whose params hash + engine version match a stored done result; return the rest.

    A case in ``wants_snapshots`` (ids) is served only with its donor's snapshots, copied by
    ``snapshots`` (a gelsweep.api.snapshots.SnapshotStore); a donor without them (files removed, or over
    the size limit) leaves it to run.
    """
    hashes = {c.params_hash for c in cases}
    donors: dict = {}
    rows = session.execute(
        select(Case, Result)
        .join(Result, Result.case_id == Case.id)
        .options(undefer(Result.series))
        .where(Case.params_hash.in_(hashes), Case.status == CaseStatus.done.value)
    ).all()
    for donor, result in rows:
        donors.setdefault((donor.params_hash, donor.engine_version), (donor, result))
    rest, served = [], []
    for c in cases:  # the files first: no copy happens while this transaction holds the store's write lock
        hit = donors.get((c.params_hash, c.engine_version))
        if hit is None:
            rest.append(c)
            continue
        donor, result = hit
        wants = c.id in wants_snapshots
        if wants and (snapshots is None or not snapshots.copy(donor.study_id, donor.id, c.study_id, c.id)):
            rest.append(c)
            continue
        served.append((c, donor, result, wants))
    for c, donor, result, wants in served:
        owned = rowcount(
            session.execute(
                update(Case)
                .where(Case.id == c.id, Case.claim_token == token)
                .values(
                    status=CaseStatus.done.value,
                    cached=True,
                    cached_from=donor.cached_from or donor.id,
                    wall_time_s=0.0,
                    particle_steps=0.0,
                    progress=1.0,
                    finished_at=utcnow(),
                    lease_owner=None,
                )
            )
        )
        if owned:  # a case cancelled (or its study deleted) since the claim gets no result
            session.add(Result(case_id=c.id, metrics=dict(result.metrics), series=dict(result.series)))
        elif wants:
            snapshots.remove(c.study_id, c.id)
    if len(rest) < len(cases):
        refresh_study_status(session, {c.study_id for c in cases})
    session.commit()
    return rest


def heartbeat(session: Session, token: str, progress: float) -> int:
    n = rowcount(
        session.execute(
            update(Case)
            .where(Case.claim_token == token, Case.status == CaseStatus.running.value)
            .values(heartbeat_at=utcnow(), progress=progress)
        )
    )
    session.commit()
    return n


def write_results(session: Session, cases: list[Case], results, token: str, batch_wall_s: float) -> set[str]:
    """Store a batch's results in one transaction; cases whose lease was lost are left alone.

    Returns the ids of the cases written (the batch's lease still theirs)."""
    by_id = {r.id: r for r in results}
    now = utcnow()
    written = set()
    for c in cases:
        r = by_id.get(c.id)
        if r is None:
            values = dict(status=CaseStatus.failed.value, error="engine returned no result for this case")
        else:
            metrics = plain(dict(r.metrics or {}))
            values = dict(
                status=CaseStatus.done.value if r.status == "done" else CaseStatus.failed.value,
                error=r.error,
                wall_time_s=_num(metrics.get("wall_time_s"), batch_wall_s),
                particle_steps=_num(metrics.get("particle_steps"), None),
            )
        owned = rowcount(
            session.execute(
                update(Case)
                .where(Case.id == c.id, Case.claim_token == token)
                .values(progress=1.0, finished_at=now, lease_owner=None, **values)
            )
        )
        if owned:
            written.add(c.id)
        if owned and r is not None:
            session.add(Result(case_id=c.id, metrics=metrics, series=plain(dict(r.series or {}))))
    refresh_study_status(session, {c.study_id for c in cases})
    session.commit()
    return written


def release(session: Session, cases: list[Case], token: str) -> None:
    """Give claimed cases back to the queue (a worker shutting down mid-batch)."""
    session.execute(
        update(Case)
        .where(Case.id.in_([c.id for c in cases]), Case.claim_token == token)
        .values(
            status=CaseStatus.queued.value, lease_owner=None, claim_token=None, progress=0.0, attempts=Case.attempts - 1
        )
    )
    refresh_study_status(session, {c.study_id for c in cases})
    session.commit()


def retry_or_fail(session: Session, cases: list[Case], token: str, error: str, max_attempts: int) -> tuple[int, int]:
    """Cases whose engine process died: queued again, as after an expired lease, or failed once they
    have had ``max_attempts`` (their attempt is counted: a case that kills its engine fails in the end).
    Returns (re-queued, failed)."""
    ids = [c.id for c in cases]
    mine = and_(Case.id.in_(ids), Case.claim_token == token)
    n, failed = _fail_spent_else_requeue(
        session,
        Case,
        mine,
        max_attempts,
        failed=dict(status=CaseStatus.failed.value, error=f"{error}; {max_attempts} attempts", finished_at=utcnow()),
        queued=dict(status=CaseStatus.queued.value, progress=0.0),
    )
    refresh_study_status(session, {c.study_id for c in cases})
    session.commit()
    return n, failed


def fail_batch(session: Session, cases: list[Case], token: str, error: str) -> None:
    session.execute(
        update(Case)
        .where(Case.id.in_([c.id for c in cases]), Case.claim_token == token)
        .values(status=CaseStatus.failed.value, error=error, finished_at=utcnow(), lease_owner=None)
    )
    refresh_study_status(session, {c.study_id for c in cases})
    session.commit()


def _num(v, default):
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else default


# --- diagnoses: one row is one job; the same lease rules as cases -------------------------------


def devices_served(device: str) -> list[str]:
    """The device requests a worker on ``device`` takes (besides none): its own name, and ``cuda`` for any CUDA device."""
    return [device, "cuda"] if device.startswith("cuda:") else [device]


def claim_diagnosis(session: Session, owner: str, device: str, tries: int = 5) -> Diagnosis | None:
    """Claim the oldest queued diagnosis this worker's device can run (FOR UPDATE SKIP LOCKED on PostgreSQL)."""
    wanted = or_(Diagnosis.device.is_(None), Diagnosis.device.in_(devices_served(device)))
    for _ in range(tries):
        q = (
            select(Diagnosis.id)
            .where(Diagnosis.status == DiagnosisStatus.queued.value, wanted)
            .order_by(Diagnosis.created_at, Diagnosis.id)
            .limit(1)
        )
        if session.get_bind().dialect.name == "postgresql":
            q = q.with_for_update(skip_locked=True)
        did = session.scalar(q)
        if did is None:
            session.rollback()
            return None
        token, now = uuid.uuid4().hex, utcnow()
        n = rowcount(
            session.execute(
                update(Diagnosis)
                .where(Diagnosis.id == did, Diagnosis.status == DiagnosisStatus.queued.value)
                .values(
                    **_claimed(Diagnosis, DiagnosisStatus.running.value, owner, token, now),
                    progress_message="claimed",
                    updated_at=now,
                ),
                execution_options={"synchronize_session": False},
            )
        )
        session.commit()
        if n:  # else another worker took it between our read and our update: try the next one
            return session.scalars(
                select(Diagnosis)
                .where(Diagnosis.id == did)
                .options(undefer(Diagnosis.measured_text))
                .execution_options(populate_existing=True)
            ).one()
    return None


def diagnosis_heartbeat(session: Session, token: str, progress: float, message: str) -> int:
    now = utcnow()
    n = rowcount(
        session.execute(
            update(Diagnosis)
            .where(Diagnosis.claim_token == token, Diagnosis.status == DiagnosisStatus.running.value)
            .values(
                heartbeat_at=now,
                updated_at=now,
                progress=min(max(float(progress), 0.0), 1.0),
                progress_message=str(message)[:500],
            )
        )
    )
    session.commit()
    return n


def write_diagnosis(
    session: Session, diagnosis_id: str, token: str, result: dict, files, report_error: str | None, wall_s: float
) -> bool:
    """Store the result and report files in one transaction; False (nothing stored) if the lease was lost."""
    now = utcnow()
    cause = result.get("cause")
    owned = rowcount(
        session.execute(
            update(Diagnosis)
            .where(_held(diagnosis_id, token))
            .values(
                status=DiagnosisStatus.done.value,
                result=plain(result),
                error=None,
                report_error=report_error,
                cause=None if cause is None else str(cause)[:200],
                progress=1.0,
                progress_message="done",
                finished_at=now,
                updated_at=now,
                lease_owner=None,
                wall_time_s=wall_s,
            )
        )
    )
    if owned:
        session.execute(delete(DiagnosisFile).where(DiagnosisFile.diagnosis_id == diagnosis_id))
        for name, media_type, content in files:
            session.add(
                DiagnosisFile(
                    diagnosis_id=diagnosis_id, name=name, media_type=media_type, size=len(content), content=content
                )
            )
    session.commit()
    return bool(owned)


def fail_diagnosis(session: Session, diagnosis_id: str, token: str, error: str, wall_s: float | None = None) -> None:
    now = utcnow()
    session.execute(
        update(Diagnosis)
        .where(_held(diagnosis_id, token))
        .values(**_diagnosis_failed(now, error, lease_owner=None, wall_time_s=wall_s))
    )
    session.commit()


def retry_or_fail_diagnosis(
    session: Session, diagnosis_id: str, token: str, error: str, max_attempts: int, wall_s: float | None = None
) -> bool:
    """A diagnosis whose engine process died: queued again (True) or, after ``max_attempts``, failed."""
    now = utcnow()
    mine = _held(diagnosis_id, token)
    again, failed = _fail_spent_else_requeue(
        session,
        Diagnosis,
        mine,
        max_attempts,
        failed=_diagnosis_failed(now, f"{error}; {max_attempts} attempts", wall_time_s=wall_s),
        queued=_diagnosis_queued(now, "engine process died: queued again"),
    )
    session.commit()
    return bool(again) and not failed


def release_diagnosis(session: Session, diagnosis_id: str, token: str) -> None:
    """Give a claimed diagnosis back to the queue (a worker shutting down), its attempt not counted."""
    session.execute(
        update(Diagnosis)
        .where(_held(diagnosis_id, token))
        .values(
            **_diagnosis_queued(
                utcnow(),
                "released by a stopping worker",
                lease_owner=None,
                claim_token=None,
                attempts=Diagnosis.attempts - 1,
            )
        )
    )
    session.commit()


def requeue_expired_diagnoses(session: Session, lease_s: float, max_attempts: int) -> int:
    """Running diagnoses whose heartbeat is older than ``lease_s`` go back to the queue, or fail after max_attempts."""
    now = utcnow()
    cutoff = now - timedelta(seconds=lease_s)
    running = and_(
        Diagnosis.status == DiagnosisStatus.running.value,
        or_(Diagnosis.heartbeat_at.is_(None), Diagnosis.heartbeat_at < cutoff),
    )
    n, failed = _fail_spent_else_requeue(
        session,
        Diagnosis,
        running,
        max_attempts,
        failed=_diagnosis_failed(now, f"lease expired {max_attempts} times (worker lost)"),
        queued=_diagnosis_queued(now, "lease expired: queued again"),
    )
    session.commit()
    if n or failed:
        log.warning("re-queued %d diagnoses with expired leases, failed %d", n, failed)
    return n


def requeue_orphan_diagnoses(session: Session, worker_id: str) -> int:
    """At start-up: re-queue running diagnoses left by a previous life of this worker or a dead process on this host."""
    owners = session.scalars(
        select(Diagnosis.lease_owner).where(Diagnosis.status == DiagnosisStatus.running.value).distinct()
    ).all()
    orphans = _orphaned(owners, worker_id)
    if not orphans:
        return 0
    n = rowcount(
        session.execute(
            update(Diagnosis)
            .where(Diagnosis.status == DiagnosisStatus.running.value, Diagnosis.lease_owner.in_(orphans))
            .values(**_diagnosis_queued(utcnow(), "worker restarted: queued again", lease_owner=None, claim_token=None))
        )
    )
    session.commit()
    log.warning("re-queued %d diagnoses left running by %s", n, ", ".join(orphans))
    return n
