"""The store side of the work queue: leases, claims, the result cache, and writing results.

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

from sqlalchemy import and_, or_, select, update
from sqlalchemy.orm import Session, undefer

from db.models import Case, CaseStatus, Result, utcnow

from .jsonsafe import plain
from .store import refresh_study_status

log = logging.getLogger("gelsweep.worker")


def requeue_expired(session: Session, lease_s: float, max_attempts: int) -> int:
    """Return running cases whose heartbeat is older than ``lease_s`` to the queue (or fail them)."""
    cutoff = utcnow() - timedelta(seconds=lease_s)
    stale = or_(Case.heartbeat_at.is_(None), Case.heartbeat_at < cutoff)
    running = and_(Case.status == CaseStatus.running.value, stale)
    study_ids = session.scalars(select(Case.study_id).where(running).distinct()).all()
    if not study_ids:
        return 0
    failed = session.execute(
        update(Case).where(running, Case.attempts >= max_attempts).values(
            status=CaseStatus.failed.value, error=f"lease expired {max_attempts} times (worker lost)",
            lease_owner=None, claim_token=None, finished_at=utcnow())
    ).rowcount
    n = session.execute(
        update(Case).where(running).values(status=CaseStatus.queued.value, lease_owner=None, claim_token=None, progress=0.0)
    ).rowcount
    refresh_study_status(session, study_ids)
    session.commit()
    if n or failed:
        log.warning("re-queued %d cases with expired leases, failed %d", n, failed)
    return n


def requeue_orphans(session: Session, worker_id: str) -> int:
    """At start-up: re-queue running cases whose owner is this worker id (a previous life of this
    process) or a dead process on this host (``host:pid`` ids), without waiting for their lease."""
    host = worker_id.rsplit(":", 1)[0]
    owners = session.scalars(select(Case.lease_owner).where(Case.status == CaseStatus.running.value).distinct()).all()
    orphans = [o for o in owners if o and (o == worker_id or (o.rsplit(":", 1)[0] == host and not _pid_alive(o)))]
    if not orphans:
        return 0
    study_ids = session.scalars(select(Case.study_id).where(Case.lease_owner.in_(orphans)).distinct()).all()
    n = session.execute(update(Case).where(Case.status == CaseStatus.running.value, Case.lease_owner.in_(orphans))
                        .values(status=CaseStatus.queued.value, lease_owner=None, claim_token=None, progress=0.0)).rowcount
    refresh_study_status(session, study_ids)
    session.commit()
    log.warning("re-queued %d cases left running by %s", n, ", ".join(orphans))
    return n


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


def claim_batch(session: Session, owner: str, limit: int, tries: int = 5) -> list[Case]:
    """Claim up to ``limit`` queued cases sharing the oldest case's scenario and batch key.

    Another worker may claim the same candidates between our read and our update; the
    update then changes nothing (``WHERE status = 'queued'``) and we try the next ones.
    """
    for _ in range(tries):
        first = session.execute(
            select(Case.scenario, Case.batch_key).where(Case.status == CaseStatus.queued.value)
            .order_by(Case.created_at, Case.id).limit(1)
        ).first()
        if first is None:
            session.rollback()
            return []
        candidates = select(Case.id).where(
            Case.status == CaseStatus.queued.value, Case.scenario == first.scenario, Case.batch_key == first.batch_key
        ).order_by(Case.created_at, Case.id).limit(limit)
        if session.get_bind().dialect.name == "postgresql":
            candidates = candidates.with_for_update(skip_locked=True)
        ids = session.scalars(candidates).all()
        token = uuid.uuid4().hex
        now = utcnow()
        session.execute(
            update(Case).where(Case.id.in_(ids), Case.status == CaseStatus.queued.value).values(
                status=CaseStatus.running.value, lease_owner=owner, claim_token=token, heartbeat_at=now,
                started_at=now, attempts=Case.attempts + 1, progress=0.0),
            execution_options={"synchronize_session": False},
        )
        cases = session.scalars(select(Case).where(Case.claim_token == token).order_by(Case.index)).all()
        refresh_study_status(session, {c.study_id for c in cases})
        session.commit()
        if cases:
            return list(cases)
    return []


def serve_from_cache(session: Session, cases: list[Case], token: str) -> list[Case]:
    """Finish the cases whose params hash + engine version match a stored done result; return the rest."""
    hashes = {c.params_hash for c in cases}
    donors = {}
    rows = session.execute(
        select(Case, Result).join(Result, Result.case_id == Case.id).options(undefer(Result.series)).where(
            Case.params_hash.in_(hashes), Case.status == CaseStatus.done.value)
    ).all()
    for donor, result in rows:
        donors.setdefault((donor.params_hash, donor.engine_version), (donor, result))
    rest = []
    for c in cases:
        hit = donors.get((c.params_hash, c.engine_version))
        if hit is None:
            rest.append(c)
            continue
        donor, result = hit
        session.add(Result(case_id=c.id, metrics=dict(result.metrics), series=dict(result.series)))
        session.execute(update(Case).where(Case.id == c.id, Case.claim_token == token).values(
            status=CaseStatus.done.value, cached=True, cached_from=donor.cached_from or donor.id,
            wall_time_s=0.0, particle_steps=0.0, progress=1.0, finished_at=utcnow(), lease_owner=None))
    if len(rest) < len(cases):
        refresh_study_status(session, {c.study_id for c in cases})
    session.commit()
    return rest


def heartbeat(session: Session, token: str, progress: float) -> int:
    n = session.execute(update(Case).where(Case.claim_token == token, Case.status == CaseStatus.running.value)
                        .values(heartbeat_at=utcnow(), progress=progress)).rowcount
    session.commit()
    return n


def write_results(session: Session, cases: list[Case], results, token: str, batch_wall_s: float) -> None:
    """Store a batch's results in one transaction; cases whose lease was lost are left alone."""
    by_id = {r.id: r for r in results}
    now = utcnow()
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
        owned = session.execute(update(Case).where(Case.id == c.id, Case.claim_token == token).values(
            progress=1.0, finished_at=now, lease_owner=None, **values)).rowcount
        if owned and r is not None:
            session.add(Result(case_id=c.id, metrics=metrics, series=plain(dict(r.series or {}))))
    refresh_study_status(session, {c.study_id for c in cases})
    session.commit()


def release(session: Session, cases: list[Case], token: str) -> None:
    """Give claimed cases back to the queue (a worker shutting down mid-batch)."""
    session.execute(update(Case).where(Case.id.in_([c.id for c in cases]), Case.claim_token == token).values(
        status=CaseStatus.queued.value, lease_owner=None, claim_token=None, progress=0.0,
        attempts=Case.attempts - 1))
    refresh_study_status(session, {c.study_id for c in cases})
    session.commit()


def fail_batch(session: Session, cases: list[Case], token: str, error: str) -> None:
    session.execute(update(Case).where(Case.id.in_([c.id for c in cases]), Case.claim_token == token).values(
        status=CaseStatus.failed.value, error=error, finished_at=utcnow(), lease_owner=None))
    refresh_study_status(session, {c.study_id for c in cases})
    session.commit()


def _num(v, default):
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else default
