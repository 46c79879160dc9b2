"""The engine child process: same results as in-process, errors carried back, a dead child replaced."""

import os
import signal
import threading

import pytest
from e2e_support import comparable

from gelsweep.api.engine_process import EngineProcess


@pytest.fixture
def proc():
    p = EngineProcess(poll_s=0.05)
    yield p
    p.close()


def collision_cases(cors):
    from gelsweep.engine import scenarios

    sc = scenarios.get("collision")
    return [scenarios.Case(f"c{k}", sc.validate({"cor": c}), 0) for k, c in enumerate(cors)]


def test_child_results_equal_in_process_results_and_errors_come_back(engine_runs, proc):
    from gelsweep.engine import scenarios

    cases = collision_cases([0.3, 0.9])
    out = proc.run("collision", cases, "cpu", lambda f, m: None)
    ref = scenarios.get("collision").run(cases)
    assert [comparable(r.metrics) for r in out] == [comparable(r.metrics) for r in ref]
    with pytest.raises(RuntimeError, match="unknown scenario 'nope'"):
        proc.run("nope", cases, "cpu", lambda f, m: None)
    assert proc.run("collision", cases[:1], "cpu", lambda f, m: None)[0].status == "done"  # the child lived on


def test_a_killed_child_fails_its_batch_and_the_next_batch_gets_a_new_one(engine_runs, proc):
    proc.run("collision", collision_cases([0.5]), "cpu", lambda f, m: None)  # child up and warm
    first = proc.proc.pid
    threading.Timer(0.3, os.kill, (first, signal.SIGKILL)).start()
    with pytest.raises(RuntimeError, match="engine process died"):
        proc.run("collision", collision_cases([0.5] * 40), "cpu", lambda f, m: None)
    assert proc.run("collision", collision_cases([0.5]), "cpu", lambda f, m: None)[0].status == "done"
    assert proc.proc.pid != first
