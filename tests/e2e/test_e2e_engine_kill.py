"""A killed engine process: its cases run again (the attempt limit of an expired lease) and are done
exactly once; and the engine process ends with its parent, even mid-batch."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from sqlalchemy import func, select

from gelsweep.api.main import create_app
from gelsweep.api.registry import Registry
from gelsweep.api.settings import Settings
from gelsweep.api.worker import Worker
from gelsweep.db.models import Case, Result

ROOT = Path(__file__).resolve().parents[2]


def alive(pid: int) -> bool:
    """Whether the process runs (a zombie, dead but not yet reaped, does not)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, IndexError):
        return False
    return state not in ("Z", "X")


def kill_child_mid_batch(worker: Worker) -> threading.Thread:
    """Run one worker cycle in a thread and SIGKILL its engine child once the batch is under way."""
    t = threading.Thread(target=worker.run_once)
    t.start()
    proc = worker._engine.procs[0]
    t0 = time.monotonic()
    while not (worker.stats.busy and proc.proc is not None and proc.proc.is_alive()):
        assert time.monotonic() - t0 < 60 and t.is_alive(), "the batch did not start"
        time.sleep(0.01)
    time.sleep(0.2)
    os.kill(proc.proc.pid, signal.SIGKILL)
    t.join(60)
    return t


@pytest.fixture
def store(tmp_path, engine_runs):
    from fastapi.testclient import TestClient

    def make(**over):
        settings = Settings(
            database_url=f"sqlite:///{tmp_path / 'kill.db'}",
            worker=False,
            engine_process=True,
            worker_id="kill-test",
            batch_size=200,
            heartbeat_s=0.05,
            **over,
        )
        app = create_app(settings, Registry())
        return settings, app, TestClient(app)

    return make


def test_a_killed_engine_process_runs_its_cases_again_and_each_is_done_once(store):
    settings, app, client = store(max_attempts=3)
    with client:
        sid = client.post(
            "/studies",
            json={"scenario": "collision", "sweep": {"cor": {"start": 0.3, "stop": 0.9, "num": 60}}, "seeds": 2},
        ).json()["id"]
        w = Worker(app.state.db, settings, app.state.registry)
        try:
            kill_child_mid_batch(w)
            with app.state.db.session() as s:
                rows = s.execute(select(Case.status, Case.attempts, Case.error).where(Case.study_id == sid)).all()
            assert {(r.status, r.attempts) for r in rows} == {("queued", 1)}, rows[:3]
            assert w.run_once()  # a new engine process runs the batch
        finally:
            w.stop()
        study = client.get(f"/studies/{sid}").json()
        assert study["status"] == "done" and study["counts"]["done"] == 120
        with app.state.db.session() as s:
            per_case = s.execute(select(Result.case_id, func.count()).group_by(Result.case_id)).all()
            attempts = set(s.scalars(select(Case.attempts).where(Case.study_id == sid)))
        assert len(per_case) == 120 and {n for _, n in per_case} == {1}  # one result per case
        assert attempts == {2}


def test_cases_whose_engine_dies_at_every_attempt_fail_at_the_limit(store):
    settings, app, client = store(max_attempts=1)
    with client:
        sid = client.post(
            "/studies", json={"scenario": "collision", "sweep": {"cor": {"start": 0.3, "stop": 0.9, "num": 100}}}
        ).json()["id"]
        w = Worker(app.state.db, settings, app.state.registry)
        try:
            kill_child_mid_batch(w)
        finally:
            w.stop()
        case = client.get(f"/cases/{sid}-0000").json()
        assert case["status"] == "failed" and case["attempts"] == 1
        assert "engine process died" in case["error"] and "1 attempts" in case["error"]


PARENT = """
import sys, time
from gelsweep.api.engine_process import EngineProcess
from gelsweep.engine import scenarios
sc = scenarios.get("compression")
cases = [scenarios.Case(f"c{k}", sc.validate({}), k) for k in range(4)]  # minutes on a CPU core
p = EngineProcess()
p._start()
print(p.proc.pid, flush=True)
p.run("compression", cases, "cpu", lambda f, m="": None)
"""


def test_the_engine_process_ends_with_its_parent_mid_batch(engine_runs):
    parent = subprocess.Popen(
        [sys.executable, "-c", PARENT],
        stdout=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    try:
        child = int(parent.stdout.readline())
        time.sleep(3)  # the child is at work on its batch (importing, compiling or stepping)
        assert alive(child)
        parent.kill()
        parent.wait(10)
        t0 = time.monotonic()
        while alive(child) and time.monotonic() - t0 < 10:
            time.sleep(0.05)
        gone, took = not alive(child), time.monotonic() - t0
        print(f"engine process gone {took:.2f} s after its parent")
    finally:
        parent.kill()
        if "child" in locals() and alive(child):
            os.kill(child, signal.SIGKILL)
    assert gone, "the engine process outlived its parent"
    assert took < 3, took  # the watchdog polls twice a second


def test_a_child_started_from_a_thread_that_ended_lives_on(engine_runs):
    # a sub-batch's child is started from a short-lived thread: the child must follow the
    # worker process, not that thread (prctl's PR_SET_PDEATHSIG would kill it with the thread)
    from gelsweep.api.engine_process import EngineProcess
    from gelsweep.engine import scenarios

    p = EngineProcess(poll_s=0.05)
    try:
        t = threading.Thread(target=p._start)
        t.start()
        t.join()
        time.sleep(1.0)
        sc = scenarios.get("collision")
        (r,) = p.run("collision", [scenarios.Case("c", sc.validate({}), 0)], "cpu", lambda f, m="": None)
        assert r.status == "done"
    finally:
        p.close()
