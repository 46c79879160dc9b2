"""Delete, rerun-failed and cancel (running cases dropped), with and without the API token; the live-progress stream."""

import threading

from fake_scenario import FakeScenario
from fastapi.testclient import TestClient
from pydantic import SecretStr
from sqlalchemy import func, select

from gelsweep.api.main import create_app
from gelsweep.api.registry import Registry
from gelsweep.api.worker import Worker
from gelsweep.db.models import Case, Result, StudyTag

SPEC = {"scenario": "fake", "sweep": {"cor": [0.2, 0.6, 1.0]}, "seeds": 2, "tags": ["m"]}
TOKEN = "tok-123"


def rows(app, model, **where):
    with app.state.db.session() as s:
        q = select(func.count()).select_from(model)
        for k, v in where.items():
            q = q.where(getattr(model, k) == v)
        return s.scalar(q)


def drain(app, settings, fake):
    w = Worker(app.state.db, settings, Registry({"fake": fake}))
    while w.run_once():
        pass


def test_delete_removes_the_study_its_cases_results_and_tags(client, app, settings, fake):
    sid = client.post("/studies", json=SPEC).json()["id"]
    other = client.post("/studies", json=SPEC).json()["id"]
    drain(app, settings, fake)
    assert rows(app, Result) == 12
    r = client.delete(f"/studies/{sid}")
    assert r.status_code == 200 and r.json() == {"id": sid, "deleted_cases": 6}
    assert client.get(f"/studies/{sid}").status_code == 404
    assert rows(app, Case, study_id=sid) == 0 and rows(app, StudyTag, study_id=sid) == 0
    assert (
        rows(app, Result) == 6 and client.get(f"/studies/{other}").json()["counts"]["done"] == 6
    )  # the other is intact
    assert client.delete(f"/studies/{sid}").status_code == 404


def test_rerun_queues_the_failed_cases_again_and_they_run(client, app, settings):
    flaky = FakeScenario(fail_cor=0.6)
    app.state.registry = Registry({"fake": flaky})
    sid = client.post("/studies", json=SPEC).json()["id"]
    drain(app, settings, flaky)
    s = client.get(f"/studies/{sid}").json()
    assert (s["status"], s["counts"]["failed"]) == ("failed", 2)
    assert rows(app, Result) == 6  # a failed case keeps its curve to the failure
    r = client.post(f"/studies/{sid}/rerun").json()
    assert r["requeued"] == 2 and r["status"] == "running"
    s = client.get(f"/studies/{sid}").json()
    assert s["counts"]["queued"] == 2 and s["finished_at"] is None
    failed = client.get(f"/studies/{sid}/cases", params={"status": "queued"}).json()["data"]
    assert all(c["error"] is None and c["attempts"] == 0 for c in failed)
    drain(app, settings, FakeScenario())  # the cause is gone: they pass now
    s = client.get(f"/studies/{sid}").json()
    assert (s["status"], s["counts"]["done"]) == ("done", 6) and rows(app, Result) == 6
    assert client.post(f"/studies/{sid}/rerun").json()["requeued"] == 0


def test_cancel_drops_running_cases_and_the_worker_writes_nothing_for_them(client, app, settings):
    """A batch is running when the study is cancelled: its cases end cancelled, with no result."""
    started, go = threading.Event(), threading.Event()
    fake = FakeScenario()
    real_run = fake.run

    def held_run(cases, **kw):
        started.set()
        assert go.wait(10)
        return real_run(cases, **kw)

    fake.run = held_run
    sid = client.post("/studies", json=SPEC).json()["id"]
    w = Worker(app.state.db, settings.model_copy(update={"batch_size": 2}), Registry({"fake": fake}))
    t = threading.Thread(target=w.run_once)
    t.start()
    assert started.wait(10)
    assert client.get(f"/studies/{sid}").json()["counts"]["running"] == 2
    r = client.post(f"/studies/{sid}/cancel").json()
    assert r == {"id": sid, "status": "cancelled", "cancelled": 6}
    go.set()
    t.join(10)
    s = client.get(f"/studies/{sid}").json()
    assert s["status"] == "cancelled" and s["counts"]["cancelled"] == 6 and rows(app, Result) == 0
    assert not w.run_once()  # nothing queued is left to run
    page = client.get(f"/ui/studies/{sid}").text
    assert 'class="status cancelled" id="study-status">cancelled' in page and 'id="cancelled-note"' in page


def test_management_routes_need_the_token_when_one_is_set(settings):
    app = create_app(settings.model_copy(update={"api_token": SecretStr(TOKEN)}), Registry({"fake": FakeScenario()}))
    ok = {"Authorization": f"Bearer {TOKEN}"}
    with TestClient(app) as c:
        sid = c.post("/studies", json=SPEC, headers=ok).json()["id"]
        for method, path in (
            ("POST", f"/studies/{sid}/cancel"),
            ("POST", f"/studies/{sid}/rerun"),
            ("DELETE", f"/studies/{sid}"),
            ("POST", f"/ui/studies/{sid}/rerun"),
            ("POST", f"/ui/studies/{sid}/delete"),
        ):
            for headers in ({}, {"Authorization": "Bearer wrong"}):
                r = c.request(method, path, headers=headers)
                assert r.status_code == 401, (method, path, headers, r.text)
        assert c.get(f"/studies/{sid}").json()["status"] == "queued"  # nothing happened
        assert c.post(f"/studies/{sid}/rerun", headers=ok).json()["requeued"] == 0
        assert c.post(f"/studies/{sid}/cancel", headers=ok).json()["status"] == "cancelled"
        assert c.delete(f"/studies/{sid}", headers=ok).status_code == 200
        schema = c.get("/openapi.json").json()["paths"]
        for path, method in (("/studies/{study_id}", "delete"), ("/studies/{study_id}/rerun", "post")):
            op = schema[path][method]
            assert {"200", "401", "404"} <= set(op["responses"]) and op["security"] == [{"bearer": []}]


def test_without_a_token_they_are_open(client):
    sid = client.post("/studies", json=SPEC).json()["id"]
    assert client.post(f"/studies/{sid}/rerun").status_code == 200
    assert client.delete(f"/studies/{sid}").status_code == 200


def events(client, sid):
    with client.stream("GET", f"/ui/studies/{sid}/events") as s:
        assert s.headers["content-type"].startswith("text/event-stream")
        return [line for line in s.iter_lines() if line]


def test_the_event_stream_ends_when_the_study_has_finished(client, app, settings, fake):
    sid = client.post("/studies", json=SPEC).json()["id"]
    drain(app, settings, fake)
    lines = events(client, sid)
    assert lines[0].startswith("retry: ") and lines[-2] == "event: end" and '"status":"done"' in lines[-1]


def test_the_event_stream_of_a_running_study_lasts_at_most_events_max_s(settings, fake):
    app = create_app(settings.model_copy(update={"events_poll_s": 0.05, "events_max_s": 0.3}), Registry({"fake": fake}))
    with TestClient(app) as c:
        sid = c.post("/studies", json=SPEC).json()["id"]
        lines = events(c, sid)  # returns: the stream closed by itself
        assert "event: end" not in lines and '"status":"queued"' in lines[1]
        assert sum(line.startswith("data:") for line in lines) == 1  # unchanged progress is a comment only
        c.post(f"/studies/{sid}/cancel")
        lines = events(c, sid)
        assert lines[-2] == "event: end" and '"status":"cancelled"' in lines[-1]
        assert c.get("/ui/studies/nope/events").status_code == 404


class HeldEngine:
    """Stands in for the engine processes: a batch runs until close() stops it, as terminating the children does."""

    def __init__(self):
        self.started, self.stopped = threading.Event(), threading.Event()

    def run(self, scenario, cases, device, progress):
        from gelsweep.api.engine_process import EngineDied

        self.started.set()
        if not self.stopped.wait(20):
            raise AssertionError("the batch was never stopped")
        raise EngineDied("engine process died (exit code -15)")

    def close(self):
        self.stopped.set()


def test_the_worker_stops_a_batch_whose_study_was_cancelled(client, app, settings, fake):
    sid = client.post("/studies", json=SPEC).json()["id"]
    w = Worker(app.state.db, settings, Registry({"fake": fake}))
    w._engine = engine = HeldEngine()
    t = threading.Thread(target=w.run_once)
    t.start()
    assert engine.started.wait(10)
    client.post(f"/studies/{sid}/cancel")
    t.join(10)  # the next heartbeat (heartbeat_s = 0.05 s) finds none of the batch's cases its own
    assert not t.is_alive() and engine.stopped.is_set()
    s = client.get(f"/studies/{sid}").json()
    assert s["status"] == "cancelled" and s["counts"]["cancelled"] == 6 and rows(app, Result) == 0
    assert w.stats.requeued == 0 and w.stats.last_error is None  # not counted as an engine death


def test_cli_cancel_rerun_delete(client, monkeypatch):
    import json

    from click.testing import CliRunner

    import gelsweep.api.cli as cli

    real = cli.Client

    def in_process(url, token=None):
        c = real(url, token=token)
        c.http = TestClient(client.app)  # a fresh one each time: the command closes its client
        return c

    monkeypatch.setattr(cli, "Client", in_process)
    sid = client.post("/studies", json=SPEC).json()["id"]
    runner = CliRunner()
    r = runner.invoke(cli.main, ["cancel", sid])
    assert r.exit_code == 0 and json.loads(r.stdout)["cancelled"] == 6, r.output
    assert "6 cases cancelled; status cancelled" in r.stderr
    r = runner.invoke(cli.main, ["rerun", sid])
    assert r.exit_code == 0 and json.loads(r.stdout)["requeued"] == 0
    r = runner.invoke(cli.main, ["delete", sid])
    assert r.exit_code == 0 and json.loads(r.stdout) == {"id": sid, "deleted_cases": 6}
    r = runner.invoke(cli.main, ["delete", sid])
    assert r.exit_code == 1 and "404" in r.output and f"no study '{sid}'" in r.output
