"""Worker: one batch per (scenario, batch key), results in the store, cache hits, lease expiry, failures."""

from datetime import timedelta

from sqlalchemy import select, update

from gelsweep.api.claims import claim_batch, requeue_expired
from gelsweep.api.registry import Registry
from gelsweep.api.settings import Settings
from gelsweep.api.worker import Worker
from gelsweep.db.models import Case, utcnow


def submit(client, **spec) -> str:
    r = client.post("/studies", json={"scenario": "fake", **spec})
    assert r.status_code == 202, r.text
    return r.json()["id"]


def cases(app, sid):
    with app.state.db.session() as s:
        return s.scalars(select(Case).where(Case.study_id == sid).order_by(Case.index)).all()


def test_cases_with_different_batch_keys_run_in_separate_batches(client, worker, fake):
    sid = submit(client, sweep={"particles": [50, 80], "cor": [0.2, 0.4, 0.6]})
    while worker.run_once():
        pass
    assert sorted(len(b) for b in fake.runs) == [3, 3]
    for batch in fake.runs:  # every batch holds one particle count
        assert len({c.params["particles"] for c in cases(client.app, sid) if c.id in batch}) == 1
    assert client.get(f"/studies/{sid}").json()["status"] == "done"


def test_batch_size_limits_a_claim(client, app, settings, fake):
    w = Worker(app.state.db, settings.model_copy(update={"batch_size": 2}), Registry({"fake": fake}))
    submit(client, sweep={"cor": [0.2, 0.4, 0.6, 0.8, 1.0]})
    while w.run_once():
        pass
    assert [len(b) for b in fake.runs] == [2, 2, 1]
    assert w.stats.engine_runs == 3 and w.stats.cases_simulated == 5


def test_identical_cases_are_served_from_the_store(client, app, worker, fake):
    first = submit(client, sweep={"cor": [0.2, 0.6]}, seeds=2)
    worker.run_once()
    assert worker.stats.cases_simulated == 4
    again = submit(client, sweep={"cor": [0.6, 0.9]}, seeds=2)  # cor 0.6 twice cached, 0.9 new
    while worker.run_once():
        pass
    assert worker.stats.cases_simulated == 6 and worker.stats.cases_cached == 2
    assert fake.runs[-1] == [f"{again}-0002", f"{again}-0003"]
    cs = {c.id: c for c in cases(app, again)}
    hit = cs[f"{again}-0001"]
    assert hit.cached and hit.cached_from == f"{first}-0003" and hit.status == "done"
    assert hit.result.metrics == cases(app, first)[3].result.metrics
    assert client.get(f"/studies/{again}/results").json()["rows"][0]["cached"] is True


def test_failed_case_does_not_sink_its_batch(client, app, settings):
    from fake_scenario import FakeScenario

    fake = FakeScenario(fail_cor=0.4)
    w = Worker(app.state.db, settings, Registry({"fake": fake}))
    sid = submit(client, sweep={"cor": [0.2, 0.4, 0.6]})
    w.run_once()
    assert [c.status for c in cases(app, sid)] == ["done", "failed", "done"]
    assert cases(app, sid)[1].error == "blew up (fake)"
    s = client.get(f"/studies/{sid}").json()
    assert s["status"] == "failed" and s["counts"] == {
        "queued": 0,
        "running": 0,
        "done": 2,
        "failed": 1,
        "cancelled": 0,
    }


def test_engine_exception_fails_the_batch_with_the_reason(client, app, settings, fake):
    def boom(*a, **k):
        raise RuntimeError("kernel compile failed")

    fake.run = boom
    w = Worker(app.state.db, settings, Registry({"fake": fake}))
    sid = submit(client, sweep={"cor": [0.2, 0.4]})
    w.run_once()
    assert {(c.status, c.error) for c in cases(app, sid)} == {("failed", "RuntimeError: kernel compile failed")}
    assert w.stats.last_error == "RuntimeError: kernel compile failed"


def test_expired_lease_is_requeued_and_run_again(client, app, settings, worker, fake):
    sid = submit(client, sweep={"cor": [0.2, 0.4]})
    with app.state.db.session() as s:  # a worker claims, then dies without a heartbeat
        claimed = claim_batch(s, "dead-worker", 10)
        assert len(claimed) == 2
        assert claim_batch(s, "other", 10) == []  # nothing left to claim
        assert requeue_expired(s, settings.lease_s, settings.max_attempts) == 0  # lease still fresh
        s.execute(update(Case).values(heartbeat_at=utcnow() - timedelta(seconds=settings.lease_s + 1)))
        s.commit()
    assert worker.run_once()
    assert worker.stats.requeued == 2 and fake.runs == [[f"{sid}-0000", f"{sid}-0001"]]
    assert [(c.status, c.attempts) for c in cases(app, sid)] == [("done", 2), ("done", 2)]


def test_lease_expired_too_often_fails_the_case(client, app, settings):
    sid = submit(client, sweep={"cor": [0.2]})
    with app.state.db.session() as s:
        for _ in range(settings.max_attempts):
            claim_batch(s, "dying", 10)
            s.execute(update(Case).values(heartbeat_at=utcnow() - timedelta(seconds=settings.lease_s + 1)))
            s.commit()
            requeue_expired(s, settings.lease_s, settings.max_attempts)
    (c,) = cases(app, sid)
    assert c.status == "failed" and "lease expired 3 times" in c.error


def test_late_results_of_a_lost_lease_are_dropped(client, app, settings, fake):
    from gelsweep.api.claims import write_results

    sid = submit(client, sweep={"cor": [0.2]})
    with app.state.db.session() as s:
        (old,) = claim_batch(s, "slow", 10)
        s.execute(update(Case).values(heartbeat_at=utcnow() - timedelta(seconds=settings.lease_s + 1)))
        s.commit()
        requeue_expired(s, settings.lease_s, settings.max_attempts)
        (new,) = claim_batch(s, "fresh", 10)
        stale = fake.run([_engine_case(old)])
        write_results(s, [old], stale, old.claim_token, 1.0)  # the slow worker comes back
    (c,) = cases(app, sid)
    assert c.status == "running" and c.lease_owner == "fresh" and c.result is None


def _engine_case(c):
    from gelsweep.engine.scenarios.base import Case as EngineCase

    return EngineCase(c.id, dict(c.params), c.seed)


def test_heartbeat_moves_while_the_engine_runs(client, app, settings, fake):
    import time

    seen, original = [], fake.run

    def slow(cases, device="cpu", progress=None):
        for k in range(4):
            time.sleep(0.06)
            progress((k + 1) / 4, "slow")
        with app.state.db.session() as s:
            seen.extend(s.scalars(select(Case.progress)).all())
        return original(cases)

    fake.run = slow
    w = Worker(app.state.db, settings, Registry({"fake": fake}))
    sid = submit(client, sweep={"cor": [0.2]})
    w.run_once()
    assert seen and 0 < seen[0] <= 1.0  # the heartbeat stored the engine's progress mid-run
    assert cases(app, sid)[0].status == "done"


def test_settings_read_database_url_from_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("DATABASE_URL", "sqlite:///from-env.db")
    monkeypatch.setenv("GELSWEEP_MAX_CASES", "7")
    s = Settings()
    assert s.database_url == "sqlite:///from-env.db" and s.max_cases == 7
    assert Settings(database_url="sqlite:///kw.db").database_url == "sqlite:///kw.db"


def test_numpy_and_nan_metrics_are_stored_as_plain_json(client, app, settings, fake):
    import numpy as np

    original = fake.run

    def numpy_run(cases, device="cpu", progress=None):
        out = original(cases)
        for r in out:
            r.metrics.update(f32=np.float32(1.5), bad=float("nan"), n=np.int64(3))
            r.series["stress_strain"]["strain"] = np.array(r.series["stress_strain"]["strain"])
        return out

    fake.run = numpy_run
    w = Worker(app.state.db, settings, Registry({"fake": fake}))
    sid = submit(client, sweep={"cor": [0.2]})
    w.run_once()
    m = client.get(f"/cases/{sid}-0000").json()
    assert (m["metrics"]["f32"], m["metrics"]["bad"], m["metrics"]["n"]) == (1.5, None, 3)
    assert m["series"]["stress_strain"]["strain"] == [0.0, 0.01, 0.02]


def test_start_requeues_cases_of_dead_local_processes_at_once(client, app, settings, fake):
    import socket

    from gelsweep.api.claims import requeue_orphans

    sid = submit(client, sweep={"cor": [0.2, 0.4, 0.6]})
    host = socket.gethostname()
    with app.state.db.session() as s:  # three owners: a dead local pid, a live local pid, another host
        for owner, limit in ((f"{host}:999999999", 1), (f"{host}:1", 1), ("elsewhere:5", 1)):
            claim_batch(s, owner, limit)
        assert requeue_orphans(s, f"{host}:12345") == 1
    assert [(c.status, c.lease_owner) for c in cases(app, sid)] == [
        ("queued", None),
        ("running", f"{host}:1"),
        ("running", "elsewhere:5"),
    ]
    with app.state.db.session() as s:  # our own id found running at start-up is a previous life's
        assert requeue_orphans(s, "elsewhere:5") == 1


def test_shutdown_mid_batch_gives_the_cases_back(client, app, settings, fake):
    w = Worker(app.state.db, settings, Registry({"fake": fake}))

    def interrupted(cases, device="cpu", progress=None):
        w._stop.set()  # what stop() does while the engine runs
        raise RuntimeError("engine process died (exit code -15)")

    fake.run = interrupted
    sid = submit(client, sweep={"cor": [0.2, 0.4]})
    w.run_once()
    assert [(c.status, c.attempts, c.lease_owner) for c in cases(app, sid)] == [("queued", 0, None)] * 2


def test_two_workers_on_one_store_never_run_a_case_twice(client, app, settings):
    from fake_scenario import FakeScenario, drain_concurrently, slowed

    sid = submit(client, sweep={"cor": {"start": 0.05, "stop": 1.0, "num": 40}})
    fakes = [slowed(FakeScenario(), 0.01), slowed(FakeScenario(), 0.01)]
    workers = [
        Worker(app.state.db, settings.model_copy(update={"batch_size": 3, "worker_id": f"w{k}"}), Registry({"fake": f}))
        for k, f in enumerate(fakes)
    ]
    drain_concurrently(workers)
    ran = [cid for f in fakes for batch in f.runs for cid in batch]
    assert sorted(ran) == sorted(f"{sid}-{i:04d}" for i in range(40))  # each case exactly once
    assert all(f.runs for f in fakes), [(w.settings.worker_id, w.stats) for w in workers]  # and both took part
    assert client.get(f"/studies/{sid}").json()["counts"]["done"] == 40


def test_stopped_between_claim_and_run_gives_the_batch_back_unrun(client, app, settings, fake):
    w = Worker(app.state.db, settings, Registry({"fake": fake}))
    sid = submit(client, sweep={"cor": [0.2, 0.4]})
    w._stop.set()  # SIGTERM arrived while the batch was being claimed
    assert w.run_once()
    assert fake.runs == []
    assert [(c.status, c.attempts, c.lease_owner) for c in cases(app, sid)] == [("queued", 0, None)] * 2
