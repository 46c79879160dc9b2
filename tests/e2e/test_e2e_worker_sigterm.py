"""SIGTERM to a `gelsweep worker` mid-batch: the engine child stops, the batch goes back to the queue, the process exits 0."""

import os
import signal
import sqlite3
import subprocess
import sys
import time

from e2e_support import ROOT, TINY_COMPRESSION


def rows(db):
    with sqlite3.connect(db) as conn:
        return conn.execute("select status, attempts, lease_owner, claim_token from cases order by id").fetchall()


def test_sigterm_releases_the_batch_in_flight(engine_runs, tmp_path):
    from fastapi.testclient import TestClient

    from gelsweep.api.main import create_app
    from gelsweep.api.settings import Settings

    db = tmp_path / "w.db"
    with TestClient(create_app(Settings(database_url=f"sqlite:///{db}", worker=False))) as c:
        assert c.post("/studies", json=TINY_COMPRESSION).status_code == 202
    log = open(tmp_path / "worker.log", "wb")
    env = {
        **os.environ,
        "PYTHONPATH": str(ROOT),
        "GELSWEEP_POLL_S": "0.1",
        "GELSWEEP_HEARTBEAT_S": "0.3",
        "GELSWEEP_WORKER_ID": "sigterm-test",
    }
    p = subprocess.Popen(
        [sys.executable, "-m", "gelsweep.api", "worker", "--database-url", f"sqlite:///{db}"],
        cwd=ROOT,
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    try:
        t0 = time.monotonic()
        while [r[0] for r in rows(db)] != ["running", "running"]:
            assert time.monotonic() - t0 < 60 and p.poll() is None, (tmp_path / "worker.log").read_text()
            time.sleep(0.05)
        time.sleep(1.0)  # the engine child is up and working on the batch
        t_term = time.monotonic()
        p.send_signal(signal.SIGTERM)
        assert p.wait(20) == 0
        assert time.monotonic() - t_term < 15  # it did not finish the batch first
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(5)
        log.close()
    text = (tmp_path / "worker.log").read_text()
    assert "released 2 cases back to the queue on shutdown" in text, text
    assert rows(db) == [("queued", 0, None, None)] * 2
