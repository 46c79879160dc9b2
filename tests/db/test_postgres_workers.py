"""Worker processes on PostgreSQL: two drain a study, one killed mid-batch, the database restarted under them.

Each worker is a separate process (tests/db/pg_worker.py: the real Worker loop, a cheap fake
scenario that logs every batch it starts and finishes). Skipped where PostgreSQL or psycopg is
missing; CI installs both (.ci/run).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest
from pg_cluster import Cluster, available
from sqlalchemy import func, select, text

REASON = available()
# skipped where PostgreSQL or psycopg is missing, except in CI (CI=true): there the cluster fixture fails
pytestmark = pytest.mark.skipif(REASON is not None and not os.environ.get("CI"), reason=REASON or "")
HERE = Path(__file__).resolve().parent
N = 200


@pytest.fixture(scope="module")
def cluster():
    assert REASON is None, f"CI runs the PostgreSQL tests: {REASON}"
    c = Cluster()
    c.url = c.start()
    yield c
    c.stop()


@pytest.fixture
def db(cluster):
    from gelsweep.db import Database

    d = Database(cluster.url, apply_migrations=False)
    with d.engine.begin() as c:  # a clean schema per test
        c.execute(text("DROP SCHEMA public CASCADE; CREATE SCHEMA public"))
    d.dispose()
    d = Database(cluster.url)
    yield d
    d.dispose()


@pytest.fixture
def submit(db, cluster):
    """Submit a study of ``n`` fake cases through the API (no worker in the app); returns its id."""
    sys.path.insert(0, str(HERE.parent / "api"))
    from fake_scenario import FakeScenario
    from fastapi.testclient import TestClient

    from gelsweep.api.main import create_app
    from gelsweep.api.registry import Registry
    from gelsweep.api.settings import Settings

    def go(n: int = N) -> str:
        app = create_app(
            Settings(database_url=cluster.url, worker=False, max_cases=10_000), Registry({"fake": FakeScenario()})
        )
        with TestClient(app) as client:
            r = client.post(
                "/studies", json={"scenario": "fake", "sweep": {"cor": {"start": 0.01, "stop": 1, "num": n}}}
            )
            assert r.status_code == 202, r.text
            return r.json()["id"]

    return go


class Workers:
    def __init__(self, url: str, tmp: Path):
        self.url, self.tmp, self.procs = url, tmp, {}

    def start(self, wid: str, sleep_s: float = 0.05, hang: bool = False, **env) -> subprocess.Popen:
        log = self.tmp / f"{wid}.runs"
        out = open(self.tmp / f"{wid}.out", "ab")
        p = subprocess.Popen(
            [sys.executable, str(HERE / "pg_worker.py"), self.url, wid, str(log), str(sleep_s), "1" if hang else "0"],
            stdout=out,
            stderr=subprocess.STDOUT,
            env={**os.environ, **{k: str(v) for k, v in env.items()}},
        )
        self.procs[wid] = p
        return p

    def runs(self, wid: str, what: str = "done") -> list[str]:
        log = self.tmp / f"{wid}.runs"
        lines = log.read_text().splitlines() if log.exists() else []
        return [cid for line in lines if line.startswith(what + " ") for cid in line.split()[1:]]

    def output(self, tail: int = 3000) -> str:
        return "\n".join(f"--- {w}\n" + (self.tmp / f"{w}.out").read_text()[-tail:] for w in self.procs)

    def stop_all(self) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in self.procs.values():
            try:
                p.wait(15)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(5)


@pytest.fixture
def workers(cluster, tmp_path):
    w = Workers(cluster.url, tmp_path)
    yield w
    w.stop_all()


def counts(db, sid) -> dict[str, int]:
    from gelsweep.db.models import Case

    with db.session() as s:
        return dict(
            s.execute(select(Case.status, func.count()).where(Case.study_id == sid).group_by(Case.status)).all()
        )


def wait_done(db, sid, workers, timeout_s: float) -> dict[str, int]:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        try:
            c = counts(db, sid)
        except Exception:  # the database is restarting
            c = {}
        if c.get("done") == N:
            return c
        time.sleep(0.2)
    raise AssertionError(f"study not done after {timeout_s} s: {c}\n{workers.output()}")


def assert_complete(db, sid) -> None:
    """Every case done, exactly one result each, the study done."""
    from gelsweep.db.models import Case, Result, Study

    with db.session() as s:
        assert s.get(Study, sid).status == "done"
        statuses = Counter(s.scalars(select(Case.status).where(Case.study_id == sid)))
        assert statuses == {"done": N}
        results = s.scalar(select(func.count()).select_from(Result).join(Case).where(Case.study_id == sid))
        assert results == N
        assert s.scalar(select(func.count()).where(Case.study_id == sid, Case.lease_owner.is_not(None))) == 0


def all_ids(sid) -> list[str]:
    return [f"{sid}-{i:04d}" for i in range(N)]


def test_two_worker_processes_drain_200_cases_each_exactly_once(db, submit, workers):
    sid = submit()
    workers.start("pgA")
    workers.start("pgB")
    wait_done(db, sid, workers, 90)
    workers.stop_all()
    a, b = workers.runs("pgA"), workers.runs("pgB")
    assert sorted(a + b) == all_ids(sid), "a case ran twice or never"
    assert sorted(workers.runs("pgA", "start") + workers.runs("pgB", "start")) == all_ids(sid)
    assert a and b, "both workers took part"
    assert_complete(db, sid)
    assert all(p.returncode == 0 for p in workers.procs.values()), workers.output()  # SIGTERM: a clean exit


def test_a_worker_killed_mid_batch_loses_nothing_its_cases_run_again_after_the_lease(db, submit, workers):
    from gelsweep.db.models import Case

    sid = submit()
    lease = 2.0
    doomed = workers.start("pgDoomed", hang=True, GELSWEEP_LEASE_S=lease)
    t0 = time.monotonic()
    while not workers.runs("pgDoomed", "start"):
        assert time.monotonic() - t0 < 30 and doomed.poll() is None, workers.output()
        time.sleep(0.05)
    claimed = workers.runs("pgDoomed", "start")
    doomed.send_signal(signal.SIGKILL)
    doomed.wait(10)
    from gelsweep.db.models import utcnow

    killed_at = utcnow()
    with db.session() as s:
        assert {c.status for c in s.scalars(select(Case).where(Case.id.in_(claimed)))} == {"running"}
    workers.start("pgB", GELSWEEP_LEASE_S=lease)
    workers.start("pgC", GELSWEEP_LEASE_S=lease)
    wait_done(db, sid, workers, 90)
    workers.stop_all()
    survivors = workers.runs("pgB") + workers.runs("pgC")
    assert sorted(survivors) == all_ids(sid), "after the kill, every case ran once on the survivors"
    assert workers.runs("pgDoomed") == []
    assert_complete(db, sid)
    with db.session() as s:
        rows = s.scalars(select(Case).where(Case.study_id == sid)).all()
        by_id = {c.id: c for c in rows}
        assert {by_id[c].attempts for c in claimed} == {2}  # the killed batch: claimed twice
        assert {c.attempts for c in rows if c.id not in claimed} == {1}
        reclaimed = min(by_id[c].started_at for c in claimed)  # started_at is the second claim's
    # taken again only once the lease had run out (the last heartbeat was at most heartbeat_s before the kill)
    assert (reclaimed - killed_at).total_seconds() >= lease - 0.5, (reclaimed, killed_at)


def test_workers_reconnect_after_the_database_restarts_and_finish(db, submit, workers, cluster):
    sid = submit()
    workers.start("pgA", sleep_s=0.3, GELSWEEP_LEASE_S=3)
    workers.start("pgB", sleep_s=0.3, GELSWEEP_LEASE_S=3)
    t0 = time.monotonic()
    while counts(db, sid).get("done", 0) < 40:
        assert time.monotonic() - t0 < 60, workers.output()
        time.sleep(0.05)
    db.dispose()
    cluster.restart(down_s=1.5)  # mid-run: both workers are between or inside batches
    done_before = counts(db, sid).get("done", 0)
    assert done_before < N, "the restart came too late to test anything"
    wait_done(db, sid, workers, 120)
    workers.stop_all()
    assert_complete(db, sid)
    ran = Counter(workers.runs("pgA") + workers.runs("pgB"))
    assert set(ran) == set(all_ids(sid))  # a batch whose write the restart broke may have run twice; none lost
    assert all(p.returncode == 0 for p in workers.procs.values()), workers.output()
    out = workers.output(tail=10**7)
    assert "worker cycle failed" in out or "heartbeat failed" in out or "batch failed" in out, (
        "the restart went unnoticed"
    )
