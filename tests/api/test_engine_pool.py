"""Engine processes that split a CPU batch (``engine_jobs``): dealing, order, progress, failure, and real results."""

from __future__ import annotations

import threading
import time

import pytest
from click.testing import CliRunner
from fastapi.testclient import TestClient
from sqlalchemy import select

from gelsweep.api.engine_process import EngineError, EnginePool, EngineProcess
from gelsweep.api.main import create_app
from gelsweep.api.registry import Registry
from gelsweep.api.settings import Settings
from gelsweep.api.worker import Worker
from gelsweep.db.models import Case
from gelsweep.engine import scenarios
from gelsweep.engine.scenarios import Case as EngineCase


class FakeProc:
    """Stands in for one engine child: records its sub-batch, reports progress, can fail or block until closed."""

    def __init__(self, fail: bool = False, block: bool = False):
        self.fail, self.block = fail, block
        self.seen: list[str] = []
        self.closed = threading.Event()

    def run(self, scenario, cases, device, progress, cancel=None):
        self.seen = [c.id for c in cases]
        progress(0.5, "")
        if self.fail:
            raise EngineError("ValueError: bad kernel")
        if self.block:  # a long sub-batch: ends only when the pool stops it
            assert self.closed.wait(10), "the pool did not stop a running sub-batch"
            raise RuntimeError("engine process died (exit code -15)")
        progress(1.0, "")
        return [f"result of {c.id}" for c in cases]

    def close(self):
        self.closed.set()


def cases(n: int) -> list[EngineCase]:
    return [EngineCase(id=f"c{k}", params={}, seed=0) for k in range(n)]


def test_cases_are_dealt_round_robin_and_come_back_in_order():
    procs = [FakeProc(), FakeProc()]
    seen = []
    out = EnginePool(procs=procs).run("fake", cases(5), "cpu", lambda f, m="": seen.append(f))
    assert out == [f"result of c{k}" for k in range(5)]
    assert procs[0].seen == ["c0", "c2", "c4"] and procs[1].seen == ["c1", "c3"]
    # progress is the case-weighted mean of the sub-batches' fractions: all done is 1
    assert seen[-1] == pytest.approx(1.0) and max(seen) <= 1.0


def test_one_case_or_cuda_runs_in_the_first_child_alone():
    procs = [FakeProc(), FakeProc()]
    EnginePool(procs=procs).run("fake", cases(1), "cpu", lambda f, m="": None)
    EnginePool(procs=procs[1:] + procs[:1]).run("fake", cases(3), "cuda", lambda f, m="": None)
    assert procs[0].seen == ["c0"] and procs[1].seen == ["c0", "c1", "c2"]


def test_a_failing_sub_batch_stops_the_others_and_names_its_cases():
    procs = [FakeProc(block=True), FakeProc(fail=True)]
    t0 = time.monotonic()
    with pytest.raises(EngineError, match=r"sub-batch 2/2 \(cases c1, c3\) failed: ValueError: bad kernel"):
        EnginePool(procs=procs).run("fake", cases(4), "cpu", lambda f, m="": None)
    assert procs[0].closed.is_set() and time.monotonic() - t0 < 5


def test_a_cancelled_sub_batch_starts_no_child():
    # the pool sets the batch's cancel event before it stops the children: a sub-batch that
    # has not started its child yet must not start one and run (it might run for hours)
    cancel = threading.Event()
    cancel.set()
    p = EngineProcess()
    with pytest.raises(RuntimeError, match="cancelled"):
        p.run("collision", cases(2), "cpu", lambda f, m="": None, cancel=cancel)
    assert p.proc is None
    p.close()  # nothing to stop: a no-op


def test_engine_jobs_is_for_the_cpu_device_only():
    assert Settings(engine_jobs=4).engine_jobs == 4
    with pytest.raises(ValueError, match="engine_jobs: 2 engine processes split a batch on the cpu device only"):
        Settings(engine_jobs=2, device="cuda")
    with pytest.raises(ValueError, match="engine_jobs: more than 1 needs engine_process"):
        Settings(engine_jobs=2, engine_process=False)
    from gelsweep.api.console import main

    r = CliRunner().invoke(main, ["worker", "--jobs", "0"])
    assert r.exit_code == 2 and "engine_jobs" in r.output


def test_a_split_batch_stores_what_one_batch_stores(tmp_path):
    # batch invariance (tests/engine/test_model.py): a case's result does not depend on its
    # batch-mates, so two engine children running halves of a collision sweep store the same
    # metrics, to the bit, as one child running it whole; only the batch bookkeeping differs
    stored = {}
    for jobs in (1, 2):
        settings = Settings(
            database_url=f"sqlite:///{tmp_path / f'j{jobs}.db'}",
            worker=False,
            worker_id=f"w{jobs}",
            engine_process=True,
            engine_jobs=jobs,
            heartbeat_s=0.05,
        )
        app = create_app(settings, Registry(dict(scenarios.registry())))
        with TestClient(app) as client:
            w = Worker(app.state.db, settings)
            try:
                r = client.post("/studies", json={"scenario": "collision", "sweep": {"cor": [0.3, 0.6, 0.9]}})
                assert r.status_code == 202, r.text
                assert w.run_once()
            finally:
                w.stop()
            with app.state.db.session() as s:
                rows = s.scalars(select(Case).order_by(Case.index)).all()
                assert [c.status for c in rows] == ["done"] * 3, [c.error for c in rows]
                stored[jobs] = [dict(c.result.metrics) for c in rows]
    assert [m.pop("batch_size") for m in stored[1]] == [3, 3, 3]
    assert [m.pop("batch_size") for m in stored[2]] == [2, 1, 2]
    for m in stored[1] + stored[2]:
        for k in ("batch_wall_time_s", "wall_time_s"):
            m.pop(k, None)
    assert stored[1] == stored[2]
    assert [round(m["measured_cor"], 2) for m in stored[2]] == [0.3, 0.6, 0.9]
