"""PostgreSQL stopped under a running server: 503 with the cause and Retry-After, /health says so, and
everything answers again once it is back."""

import os
import sys
from pathlib import Path

import pytest
from pg_cluster import Cluster, available
from sqlalchemy import text

from gelsweep.db import Database

REASON = available()
# skipped where PostgreSQL or psycopg is missing, except in CI (CI=true): there the cluster fixture fails
pytestmark = pytest.mark.skipif(REASON is not None and not os.environ.get("CI"), reason=REASON or "")


@pytest.fixture(scope="module")
def cluster():
    assert REASON is None, f"CI runs the PostgreSQL tests: {REASON}"
    c = Cluster()
    c.url = c.start()
    yield c
    c.stop()


def test_a_stopped_postgresql_is_a_503_with_its_cause_and_health_reports_it(cluster):
    from fastapi.testclient import TestClient

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "api"))
    from fake_scenario import FakeScenario

    from gelsweep.api.main import create_app
    from gelsweep.api.registry import Registry
    from gelsweep.api.settings import Settings

    d = Database(cluster.url, apply_migrations=False)
    with d.engine.begin() as c:
        c.execute(text("DROP SCHEMA public CASCADE; CREATE SCHEMA public"))
    d.dispose()
    settings = Settings(database_url=cluster.url, worker=False, engine_process=False, worker_id="t")
    with TestClient(create_app(settings, Registry({"fake": FakeScenario()}))) as client:
        assert client.get("/health").json()["store"] == {"state": "ok", "cause": None}
        sid = client.post("/studies", json={"scenario": "fake"}).json()["id"]
        cluster.down()
        try:
            h = client.get("/health")
            assert h.status_code == 503 and h.headers["retry-after"] == "5", h.text
            assert h.json()["store"] == {"state": "unavailable", "cause": "the store cannot be reached"}
            for r in (
                client.post("/studies", json={"scenario": "fake"}),
                client.get(f"/studies/{sid}"),
                client.get("/studies"),
            ):
                assert r.status_code == 503 and r.headers["retry-after"] == "5", r.text
                assert r.json() == {"detail": "store unavailable: the store cannot be reached"}
                assert str(cluster.sock) not in r.text  # the driver's message (socket path) is not passed on
        finally:
            cluster.up()
        assert client.get("/health").status_code == 200
        assert client.post("/studies", json={"scenario": "fake"}).status_code == 202
        assert client.get("/studies").json()["count"] == 2
