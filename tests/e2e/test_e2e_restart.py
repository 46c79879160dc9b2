"""Stop a server with queued cases (and one left 'running' by a dead worker); a restarted server finishes them."""

import signal
import sqlite3
from datetime import UTC, datetime, timedelta

import httpx
from e2e_support import Server, comparable, direct_run

from gelsweep.api.client import Client

SPEC = {"scenario": "collision", "name": "restart", "sweep": {"cor": [0.3, 0.6, 0.9], "speed": [0.01, 0.02]}}


def test_restart_resumes_queued_and_dead_running_cases(engine_runs, tmp_path):
    db = tmp_path / "restart.db"
    first = Server(db, tmp_path / "a.log", worker=False).start()
    with Client(first.url) as c:
        sid = c.submit(SPEC)
        assert c.study(sid)["counts"]["queued"] == 6
    first.stop(signal.SIGKILL)  # dies without a word

    # a worker elsewhere had claimed case 0 and died with it: its heartbeat is old
    stale = (datetime.now(UTC) - timedelta(seconds=30)).replace(tzinfo=None).isoformat(sep=" ")
    with sqlite3.connect(db) as conn:
        conn.execute(
            "update cases set status='running', lease_owner='dead-host:1', claim_token='t', attempts=1,"
            " heartbeat_at=? where id=?",
            (stale, f"{sid}-0000"),
        )

    second = Server(db, tmp_path / "b.log", GELSWEEP_LEASE_S="5").start()
    try:
        with Client(second.url) as c:
            assert c.wait(sid, progress=False, poll_s=0.2, timeout_s=120)["status"] == "done"
            cases = c._get(f"/studies/{sid}/cases").json()["data"]
            rows = c.results(sid)
            health = httpx.get(second.url + "/health").json()["worker"]
    finally:
        second.stop()
    assert len(cases) == 6 and [x["status"] for x in cases] == ["done"] * 6
    assert [x["attempts"] for x in cases] == [2, 1, 1, 1, 1, 1]  # the dead worker's case ran again
    assert health["requeued"] == 1 and health["cases_simulated"] == 6
    direct = direct_run("collision", cases)
    for r in rows:
        assert {k: r[k] for k in comparable(direct[r["case_id"]].metrics)} == comparable(direct[r["case_id"]].metrics)
