"""The same store on PostgreSQL: migrations, claims with FOR UPDATE SKIP LOCKED, a full round trip.

Skipped where PostgreSQL or psycopg is missing (they are optional: the `postgres` extra).
"""

import os

import pytest
from pg_cluster import Cluster, available
from sqlalchemy import text

from gelsweep.db import Base, Database


def _head() -> str:
    """The newest migration's revision, from the migrations folder itself."""
    from alembic.config import Config
    from alembic.script import ScriptDirectory

    from gelsweep.db.session import MIGRATIONS

    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS))
    return ScriptDirectory.from_config(cfg).get_current_head()


REASON = available()
# skipped where PostgreSQL or psycopg is missing, except in CI (CI=true): there the cluster fixture fails
pytestmark = pytest.mark.skipif(REASON is not None and not os.environ.get("CI"), reason=REASON or "")


@pytest.fixture(scope="module")
def pg_url():
    assert REASON is None, f"CI runs the PostgreSQL tests: {REASON}"
    cluster = Cluster()
    url = cluster.start()
    yield url
    cluster.stop()


@pytest.fixture
def db(pg_url):
    d = Database(pg_url, apply_migrations=False)
    with d.engine.begin() as c:  # a clean schema per test
        c.execute(text("DROP SCHEMA public CASCADE; CREATE SCHEMA public"))
    d = Database(pg_url)
    yield d
    d.dispose()


def test_migrations_match_the_models_on_postgres(db):
    from alembic.autogenerate import compare_metadata
    from alembic.migration import MigrationContext

    with db.engine.connect() as conn:
        assert compare_metadata(MigrationContext.configure(conn), Base.metadata) == []
        assert conn.execute(text("select version_num from alembic_version")).scalar() == _head()


def test_submit_run_results_and_concurrent_workers(db, pg_url, tmp_path):
    import sys
    from pathlib import Path

    from fastapi.testclient import TestClient

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "api"))
    from fake_scenario import FakeScenario, drain_concurrently, slowed

    from gelsweep.api.main import create_app
    from gelsweep.api.registry import Registry
    from gelsweep.api.settings import Settings
    from gelsweep.api.worker import Worker

    settings = Settings(database_url=pg_url, worker=False, engine_process=False, batch_size=3)
    app = create_app(settings, Registry({"fake": FakeScenario()}))
    with TestClient(app) as client:
        sid = client.post(
            "/studies", json={"scenario": "fake", "sweep": {"cor": {"start": 0.05, "stop": 1, "num": 30}}}
        ).json()["id"]
        fakes = [slowed(FakeScenario(), 0.01), slowed(FakeScenario(), 0.01)]
        workers = [
            Worker(app.state.db, settings.model_copy(update={"worker_id": f"pg{k}"}), Registry({"fake": f}))
            for k, f in enumerate(fakes)
        ]
        drain_concurrently(workers)
        ran = sorted(cid for f in fakes for b in f.runs for cid in b)
        assert ran == sorted(f"{sid}-{i:04d}" for i in range(30)) and all(f.runs for f in fakes)
        s = client.get(f"/studies/{sid}").json()
        assert s["status"] == "done" and s["counts"]["done"] == 30
        rows = client.get(f"/studies/{sid}/results").json()["rows"]
        assert rows[0]["modulus_Pa"] == pytest.approx(50.0)
        assert (
            client.get(f"/studies/{sid}/results", params={"format": "csv", "table": "stress_strain"}).text.count("\n")
            == 1 + 90
        )


def _queued_diagnoses(db, n: int) -> list[str]:
    from gelsweep.api.store import create_diagnosis

    with db.session() as s:
        return [
            create_diagnosis(
                s,
                options={},
                measured={"tests": []},
                fmt="csv",
                text=f"t{k}",
                source="pg",
                device=None,
                engine_version="0",
            ).id
            for k in range(n)
        ]


def test_a_diagnosis_locked_by_one_claim_is_skipped_by_another(db):
    """FOR UPDATE SKIP LOCKED: a second worker claims the next diagnosis instead of waiting on the first's lock."""
    from sqlalchemy import select

    from gelsweep.api.claims import claim_diagnosis
    from gelsweep.db.models import Diagnosis

    first, second, _ = _queued_diagnoses(db, 3)
    with db.session() as holder, db.session() as other:
        # a claim in flight: the oldest queued row locked, not yet updated
        assert holder.scalar(select(Diagnosis.id).where(Diagnosis.id == first).with_for_update()) == first
        got = claim_diagnosis(other, "pg-b", "cpu")
        assert got.id == second and got.status == "running" and got.lease_owner == "pg-b"
        holder.rollback()
    with db.session() as s:
        assert claim_diagnosis(s, "pg-a", "cpu").id == first


def test_concurrent_workers_claim_each_diagnosis_once(db):
    import threading

    from gelsweep.api.claims import claim_diagnosis

    ids = _queued_diagnoses(db, 12)
    claimed, lock = [], threading.Lock()

    def drain(owner):
        with db.session() as s:
            while (d := claim_diagnosis(s, owner, "cpu")) is not None:
                with lock:
                    claimed.append(d.id)

    threads = [threading.Thread(target=drain, args=(f"pg{k}",)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert sorted(claimed) == sorted(ids)  # every one, none twice
