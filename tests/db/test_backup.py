"""`gelsweep backup`: an online copy of a running SQLite store, restored and compared row by row."""

from __future__ import annotations

import os
import sqlite3
import subprocess
import sys
import threading
from pathlib import Path

from gelsweep.db import Database

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests" / "api"))


def rows(path: Path) -> dict[str, dict]:
    """Every row of every table, by table and primary key (rowid for tables without one)."""
    con = sqlite3.connect(path)
    out = {}
    for (table,) in con.execute("select name from sqlite_master where type='table' and name not like 'sqlite_%'"):
        cur = con.execute(f'select rowid, * from "{table}"')
        out[table] = {r[0]: r[1:] for r in cur}
    con.close()
    return out


def gelsweep(*args, env=None):
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "gelsweep.api.console",
            *args,
        ],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT), **(env or {})},
    )


def test_backup_of_a_running_store_restores_every_row(tmp_path):
    from fake_scenario import FakeScenario
    from fastapi.testclient import TestClient

    from gelsweep.api.main import create_app
    from gelsweep.api.registry import Registry
    from gelsweep.api.settings import Settings
    from gelsweep.api.worker import Worker

    db_path, out = tmp_path / "live.db", tmp_path / "copy.db"
    settings = Settings(database_url=f"sqlite:///{db_path}", worker=False, engine_process=False, worker_id="w")
    fake = FakeScenario()
    app = create_app(settings, Registry({"fake": fake}))
    stop, submitted = threading.Event(), []
    with TestClient(app) as c:
        for k in range(5):  # finished studies: studies, cases, results and tags in the store
            submitted.append(
                c.post(
                    "/studies", json={"scenario": "fake", "sweep": {"cor": [0.1 * (k + 1), 0.9]}, "tags": ["a"]}
                ).json()["id"]
            )
        w = Worker(app.state.db, settings, Registry({"fake": fake}))
        while w.run_once():
            pass
        before = list(submitted)

        def write():  # the server keeps taking studies while the backup runs (inserts only: no row changes)
            k = 0
            while not stop.is_set() and k < 2000:
                submitted.append(
                    c.post("/studies", json={"scenario": "fake", "name": f"n{k}", "sweep": {"cor": [0.5, 0.6]}}).json()[
                        "id"
                    ]
                )
                k += 1

        t = threading.Thread(target=write)
        t.start()
        try:
            while len(submitted) < len(before) + 5:  # the writer is under way
                t.join(0.01)
            r = gelsweep("backup", str(out), env={"DATABASE_URL": settings.database_url})
            during = len(submitted)
        finally:
            stop.set()
            t.join(60)
        assert r.returncode == 0, r.stderr
        assert len(submitted) > during or during > len(before) + 5  # writes went on around the backup
        again = gelsweep("backup", str(out), env={"DATABASE_URL": settings.database_url})
        assert again.returncode != 0 and "exists" in again.stderr  # no silent overwrite
    live, copy = rows(db_path), rows(out)
    assert sqlite3.connect(out).execute("PRAGMA integrity_check").fetchone() == ("ok",)
    assert set(copy) == set(live)
    for table in copy:  # every row of the copy is the stored row, column for column
        assert copy[table] == {k: live[table][k] for k in copy[table]}, table
    assert len(copy["results"]) == len(live["results"]) == 10
    restored = Database(f"sqlite:///{out}")  # a restored copy opens as a store (migrations: nothing to do)
    with restored.session() as s:
        from gelsweep.db.models import Study

        ids = [x.id for x in s.query(Study)]
    restored.dispose()
    assert set(before) <= set(ids) and len(ids) == len(copy["studies"])
    assert set(ids) <= set(submitted) and len(ids) >= len(before) + 5


def test_backup_of_postgresql_prints_the_pg_dump_command():
    r = gelsweep("backup", "out.dump", env={"DATABASE_URL": "postgresql+psycopg://u:secret@db.example/gs"})
    assert r.returncode == 2
    assert "pg_dump --format=custom --file out.dump 'postgresql://u:***@db.example/gs'" in r.stderr
    assert "secret" not in r.stderr
