"""A dead engine process is not the cases' verdict: they run again under the attempt limit (a fake
engine that dies on request; tests/e2e/test_e2e_engine_kill.py kills a real one)."""

from __future__ import annotations

import fake_diagnosis
import pytest
from fake_diagnosis import CSV

from gelsweep.api.engine_process import EngineDied, EngineError
from gelsweep.api.worker import Worker


class DyingEngine:
    """Stands in for the worker's EnginePool: dies (or fails) the first ``deaths`` calls, then runs."""

    def __init__(self, registry, deaths: int, error=EngineDied):
        self.registry, self.deaths, self.error, self.calls = registry, deaths, error, 0

    def run(self, scenario, cases, device, progress):
        self.calls += 1
        if self.calls <= self.deaths:
            raise self.error("engine process died (exit code -9)")
        return self.registry.get(scenario).run(cases, device=device, progress=progress)

    def run_diagnosis(self, runner, job, device, progress):
        self.calls += 1
        if self.calls <= self.deaths:
            raise self.error("engine process died (exit code -9)")
        from gelsweep.api.diagnosis import resolve

        return resolve(runner)(job, device=device, progress=progress)

    def close(self):
        pass


def dying_worker(app, settings, fake, deaths, error=EngineDied):
    from gelsweep.api.registry import Registry

    w = Worker(app.state.db, settings, Registry({"fake": fake}))
    w._engine = DyingEngine(w.registry, deaths, error)
    return w


def test_cases_of_a_dead_engine_run_again_and_are_done_once(client, app, settings, fake):
    sid = client.post("/studies", json={"scenario": "fake", "sweep": {"cor": [0.2, 0.4]}}).json()["id"]
    w = dying_worker(app, settings, fake, deaths=2)
    for _ in range(2):
        assert w.run_once()
        assert client.get(f"/studies/{sid}").json()["counts"]["queued"] == 2
    assert w.run_once()
    cases = client.get(f"/studies/{sid}/cases").json()["data"]
    assert [(c["status"], c["attempts"]) for c in cases] == [("done", 3), ("done", 3)]
    assert len(fake.runs) == 1  # the engine ran them once (the two deaths ran nothing)


def test_cases_fail_when_the_engine_dies_at_every_attempt(client, app, settings, fake):
    sid = client.post("/studies", json={"scenario": "fake"}).json()["id"]
    w = dying_worker(app, settings, fake, deaths=10)
    for _ in range(settings.max_attempts):
        assert w.run_once()
    assert not w.run_once()
    case = client.get(f"/cases/{sid}-0000").json()
    assert case["status"] == "failed" and case["attempts"] == settings.max_attempts
    assert case["error"] == f"engine process died (exit code -9); {settings.max_attempts} attempts"


def test_an_engine_error_is_the_cases_verdict_and_not_retried(client, app, settings, fake):
    sid = client.post("/studies", json={"scenario": "fake"}).json()["id"]
    w = dying_worker(app, settings, fake, deaths=1, error=EngineError)
    assert w.run_once()
    assert client.get(f"/cases/{sid}-0000").json()["status"] == "failed"


@pytest.fixture
def engine_diagnosis(monkeypatch):
    fake_diagnosis.install(monkeypatch)


def test_a_diagnosis_of_a_dead_engine_runs_again(client, app, settings, fake, engine_diagnosis):
    did = client.post("/diagnoses", json={"measured": {"format": "csv", "text": CSV}, "options": {}}).json()["id"]
    w = dying_worker(app, settings, fake, deaths=1)
    assert w.run_once()
    assert client.get(f"/diagnoses/{did}").json()["status"] == "queued"
    assert w.run_once()
    d = client.get(f"/diagnoses/{did}").json()
    assert d["status"] == "done" and d["attempts"] == 2
