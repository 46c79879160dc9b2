"""Diagnoses: submit (201, 422 naming the field, 503 without the engine), the worker runs one, leases, report, curves."""

import csv
import io
import sys
import threading
import time
from datetime import timedelta

import fake_diagnosis
import pytest
from fake_diagnosis import CSV
from sqlalchemy import select, update

from gelsweep.api.claims import claim_diagnosis, requeue_expired_diagnoses, write_diagnosis
from gelsweep.api.registry import Registry
from gelsweep.api.worker import Worker
from gelsweep.db.models import Diagnosis, DiagnosisFile, utcnow


@pytest.fixture(autouse=True)
def engine_diagnosis(monkeypatch):
    """The fake parser, run_diagnosis and write_report in place of gelsweep.engine.diagnosis' (fast, no simulation)."""
    fake_diagnosis.install(monkeypatch)
    return fake_diagnosis


def body(text=CSV, fmt="csv", **options):
    return {"measured": {"format": fmt, "text": text, "source": "gel.csv"}, "options": options}


def submit(client, **options) -> str:
    r = client.post("/diagnoses", json=body(**options))
    assert r.status_code == 201, r.text
    return r.json()["id"]


def test_submit_is_201_with_links_and_stores_checked_options_and_si_curves(client, app):
    r = client.post("/diagnoses", json=body(seeds=3, calibrate={"modulus": [2e3, 9e4]}))
    assert r.status_code == 201, r.text
    out = r.json()
    did = out["id"]
    assert out["status"] == "queued" and r.headers["location"] == f"/diagnoses/{did}"
    assert out["links"] == {
        "self": f"/diagnoses/{did}",
        "page": f"/ui/diagnoses/{did}",
        "report": f"/diagnoses/{did}/report",
        "curves": f"/diagnoses/{did}/curves.csv",
        "measured": f"/diagnoses/{did}/measured",
    }
    d = client.get(f"/diagnoses/{did}").json()
    assert d["status"] == "queued" and d["progress"] == 0.0 and d["result"] is None and d["error"] is None
    assert d["options"]["seeds"] == 3 and d["options"]["calibrate"] == {"modulus": [2e3, 9e4]}
    assert d["options"]["samples"] == 12  # defaults filled in by DiagnosisOptions
    assert d["source"] == "gel.csv" and d["measured_format"] == "csv" and d["device"] is None
    measured = client.get(f"/diagnoses/{did}/measured").json()
    assert measured["tests"][0]["test_id"] == "A" and measured["tests"][0]["stress_Pa"] == [0.0, 1000.0, 2500.0]
    listed = client.get("/diagnoses").json()
    assert listed["count"] == 1 and listed["data"][0]["id"] == did
    assert client.get("/diagnoses", params={"status": "done"}).json()["count"] == 0


@pytest.mark.parametrize(
    "options, loc",
    [
        ({"seeds": 0}, ["body", "options", "seeds"]),
        ({"nope": 1}, ["body", "options", "nope"]),
        ({"calibrate": {"modulus": [5.0, 1.0]}}, ["body", "options", "calibrate"]),
        ({"scenario": "extrusion"}, ["body", "options", "scenario"]),
        ({"holdout": 5}, ["body", "options"]),
        ({"candidates": ["adhesion", "gravity"]}, ["body", "options", "candidates"]),
        ({"fixed": {"widht": 0.02}}, ["body", "options", "fixed"]),
        ({"fixed": {"friction": -1}}, ["body", "options", "fixed"]),
        ({"calibrate": {"gravitas": [1, 2]}}, ["body", "options", "calibrate"]),
    ],
)
def test_bad_options_are_422_naming_the_option(client, options, loc):
    r = client.post("/diagnoses", json=body(**options))
    assert r.status_code == 422, r.text
    assert [d["loc"] for d in r.json()["detail"]] == [loc]
    assert client.get("/diagnoses").json()["count"] == 0  # nothing stored


def test_bad_measured_data_is_422_naming_the_field(client):
    r = client.post("/diagnoses", json=body(text="test_id,strain,force_N\nA,0.1,2\n"))
    assert r.status_code == 422
    (err,) = r.json()["detail"]
    assert err["loc"] == ["body", "measured", "stress_kPa"] and "missing column" in err["msg"]
    r = client.post("/diagnoses", json=body(text="test_id,strain,stress_kPa\nA,abc,2\n", seeds=0))
    assert [d["loc"] for d in r.json()["detail"]] == [["body", "options", "seeds"], ["body", "measured", "strain"]]
    r = client.post("/diagnoses", json=body(text="{", fmt="json"))
    assert r.json()["detail"][0]["loc"] == ["body", "measured", "text"]
    r = client.post("/diagnoses", json=body(text='{"tests": 5}', fmt="json"))  # the parser's own TypeError
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "measured", "text"]
    for bad in (
        {"measured": {"format": "xml", "text": CSV}},
        {"measured": {"format": "csv"}},
        {**body(), "device": "tpu"},
        {**body(), "extra": 1},
        {"options": {}},
    ):
        r = client.post("/diagnoses", json=bad)
        assert r.status_code == 422, (bad, r.text)


def test_without_the_diagnosis_engine_submissions_are_503(client, monkeypatch):
    monkeypatch.setitem(sys.modules, "gelsweep.engine.diagnosis.measured", None)  # import fails
    r = client.post("/diagnoses", json=body())
    assert r.status_code == 503 and "diagnosis engine is not installed" in r.json()["detail"]


def test_unknown_ids_are_404(client):
    for path in (
        "/diagnoses/nope",
        "/diagnoses/nope/report",
        "/diagnoses/nope/curves.csv",
        "/diagnoses/nope/measured",
        "/diagnoses/nope/files/report.md",
        "/ui/diagnoses/nope",
        "/ui/diagnoses/nope/curves.svg",
    ):
        r = client.get(path)
        assert r.status_code == 404 and "nope" in r.json()["detail"], path


def test_worker_runs_a_queued_diagnosis_and_stores_result_report_and_progress(client, app, worker, settings):
    did = submit(client, seeds=3)
    seen = {}
    run = fake_diagnosis.run_diagnosis

    def slow(measured, options, device="cpu", progress=None):
        out = run(measured, options, device=device, progress=progress)
        time.sleep(4 * settings.heartbeat_s)  # heartbeats write the progress meanwhile
        seen["row"] = client.get(f"/diagnoses/{did}").json()
        return out

    import gelsweep.engine.diagnosis as dx

    dx.run_diagnosis = slow  # monkeypatched by the fixture: restored after the test
    assert worker.run_once() is True
    running = seen["row"]
    assert running["status"] == "running" and running["lease_owner"] == "test-worker" and running["attempts"] == 1
    assert running["progress"] == 0.75 and running["progress_message"] == "trying candidates"
    assert fake_diagnosis.CALLS == [
        {"tests": ["A", "B"], "seeds": 3, "calibrate": {"modulus": (1e3, 1e5)}, "device": "cpu"}
    ]
    d = client.get(f"/diagnoses/{did}").json()
    assert d["status"] == "done" and d["progress"] == 1.0 and d["cause"] == "strain_stiffening"
    assert d["lease_owner"] is None and d["finished_at"] and d["wall_time_s"] >= 0 and d["error"] is None
    r = d["result"]
    assert r["parameters"] == {"modulus": 2.5e4, "stiffening": 3.0} and r["extended_error"] == 0.03  # numpy → JSON
    assert r["candidates"][1]["heldout_error"] is None  # NaN → null
    assert r["curves"][0]["measured_Pa"] == [0.0, 1000.0, 2500.0]
    assert d["report_files"] == ["diagnosis.json", "plots/fit.png", "report.md"] and d["report_error"] is None
    assert worker.stats.diagnoses_done == 1 and worker.run_once() is False  # nothing left
    assert client.get("/diagnoses", params={"status": "done"}).json()["data"][0]["cause"] == "strain_stiffening"


def test_cases_are_claimed_before_diagnoses(client, app, worker, fake):
    did = submit(client)
    sid = client.post("/studies", json={"scenario": "fake", "sweep": {"cor": [0.2, 0.4]}}).json()["id"]
    assert worker.run_once()
    assert client.get(f"/studies/{sid}").json()["status"] == "done"
    assert client.get(f"/diagnoses/{did}").json()["status"] == "queued"
    assert worker.run_once()
    assert client.get(f"/diagnoses/{did}").json()["status"] == "done"


def test_a_worker_with_diagnoses_off_leaves_them_queued(client, app, settings, fake):
    did = submit(client)
    w = Worker(app.state.db, settings.model_copy(update={"worker_diagnoses": False}), Registry({"fake": fake}))
    assert w.run_once() is False
    assert client.get(f"/diagnoses/{did}").json()["status"] == "queued"


def test_a_failing_analysis_fails_the_diagnosis_with_the_reason(client, worker):
    did = submit(client, seed_offset=13)
    worker.run_once()
    d = client.get(f"/diagnoses/{did}").json()
    assert d["status"] == "failed" and d["error"] == "RuntimeError: calibration diverged (fake)" and d["result"] is None
    assert worker.stats.diagnoses_failed == 1
    for path in (f"/diagnoses/{did}/report", f"/diagnoses/{did}/curves.csv"):
        r = client.get(path)
        assert r.status_code == 409 and "calibration diverged" in r.json()["detail"]
    assert "calibration diverged" in client.get(f"/ui/diagnoses/{did}").text


def test_a_failing_report_keeps_the_result(client, worker):
    import gelsweep.engine.diagnosis as dx

    def broken(result, out_dir):
        raise OSError("disk full")

    dx.write_report = broken
    did = submit(client)
    worker.run_once()
    d = client.get(f"/diagnoses/{did}").json()
    assert d["status"] == "done" and d["result"]["cause"] == "strain_stiffening"
    assert d["report_files"] == [] and d["report_error"] == "write_report failed: OSError: disk full"
    page = client.get(f"/diagnoses/{did}/report")
    assert page.status_code == 200 and "has no report.md" in page.text and "disk full" in page.text
    assert client.get(f"/diagnoses/{did}/curves.csv").status_code == 200  # the curves come from the result


def test_an_expired_lease_requeues_the_diagnosis_and_it_runs_again(client, app, worker, settings):
    did = submit(client)
    with app.state.db.session() as s:
        claimed = claim_diagnosis(s, "dead-host:1", "cpu")
        assert claimed.id == did and claimed.attempts == 1 and claimed.measured_text == CSV
        lost_token = claimed.claim_token
        s.execute(update(Diagnosis).values(heartbeat_at=utcnow() - timedelta(seconds=settings.lease_s + 1)))
        s.commit()
        assert claim_diagnosis(s, "other", "cpu") is None  # running: nobody else takes it
    assert worker.run_once()  # re-queues the expired lease, then claims and runs it
    d = client.get(f"/diagnoses/{did}").json()
    assert d["status"] == "done" and d["attempts"] == 2 and worker.stats.requeued == 1
    with app.state.db.session() as s:  # the lost worker's late result is dropped
        assert write_diagnosis(s, did, lost_token, {"cause": "late"}, [], None, 1.0) is False
    assert client.get(f"/diagnoses/{did}").json()["cause"] == "strain_stiffening"


def test_a_lease_expiring_max_attempts_times_fails_the_diagnosis(client, app, settings):
    did = submit(client)
    with app.state.db.session() as s:
        for _ in range(settings.max_attempts):
            assert claim_diagnosis(s, "lost", "cpu").id == did
            s.execute(update(Diagnosis).values(heartbeat_at=utcnow() - timedelta(seconds=settings.lease_s + 1)))
            s.commit()
            requeue_expired_diagnoses(s, settings.lease_s, settings.max_attempts)
    d = client.get(f"/diagnoses/{did}").json()
    assert d["status"] == "failed" and d["error"] == f"lease expired {settings.max_attempts} times (worker lost)"


def test_a_heartbeat_keeps_a_long_diagnosis_leased(client, app, settings, fake):
    """A diagnosis longer than its lease is not taken from a worker whose heartbeat is alive."""
    short = settings.model_copy(update={"lease_s": 0.3, "heartbeat_s": 0.05})
    w = Worker(app.state.db, short, Registry({"fake": fake}))
    did = submit(client)
    run = fake_diagnosis.run_diagnosis

    def long(*a, **k):
        for _ in range(10):  # 1 s: more than 3 leases
            time.sleep(0.1)
            with app.state.db.session() as s:
                assert requeue_expired_diagnoses(s, short.lease_s, short.max_attempts) == 0
        return run(*a, **k)

    import gelsweep.engine.diagnosis as dx

    dx.run_diagnosis = long
    w.run_once()
    assert client.get(f"/diagnoses/{did}").json()["status"] == "done"


def test_a_stopping_worker_gives_the_diagnosis_back_unrun(client, app, worker):
    did = submit(client)
    worker._stop.set()
    assert worker.run_once()
    d = client.get(f"/diagnoses/{did}").json()
    assert d["status"] == "queued" and d["attempts"] == 0 and d["lease_owner"] is None
    assert fake_diagnosis.CALLS == []


def test_orphans_of_a_previous_life_are_requeued_at_start(client, app, settings, fake):
    did = submit(client)
    with app.state.db.session() as s:
        claim_diagnosis(s, settings.worker_id, "cpu")
    w = Worker(app.state.db, settings, Registry({"fake": fake}))
    w._requeue_orphans()
    assert client.get(f"/diagnoses/{did}").json()["status"] == "queued"


def test_workers_take_only_diagnoses_their_device_serves(client, app):
    ids = {}
    for device in ("cuda", "cuda:1", "cpu"):
        r = client.post("/diagnoses", json={**body(), "device": device})
        ids[device] = r.json()["id"]
    with app.state.db.session() as s:
        assert claim_diagnosis(s, "w0", "cuda:0").id == ids["cuda"]
        assert claim_diagnosis(s, "w0", "cuda:0") is None  # cuda:1 and cpu are not for it
        assert claim_diagnosis(s, "w1", "cuda:1").id == ids["cuda:1"]
        assert claim_diagnosis(s, "w2", "cpu").id == ids["cpu"]


def test_report_page_renders_the_markdown_with_its_plots(client, worker):
    did = submit(client)
    worker.run_once()
    r = client.get(f"/diagnoses/{did}/report")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    html = r.text
    assert "<h1>Diagnosis</h1>" in html and "<strong>strain_stiffening</strong>" in html
    assert "<table>" in html and "<td>adhesion</td>" in html
    assert f'<img src="/diagnoses/{did}/files/plots/fit.png" alt="fit of every test"' in html
    assert f'href="/diagnoses/{did}/files/diagnosis.json"' in html
    assert "<b>raw html</b>" not in html and "&lt;b&gt;raw html&lt;/b&gt;" in html  # upload text is never HTML
    png = client.get(f"/diagnoses/{did}/files/plots/fit.png")
    assert png.status_code == 200 and png.headers["content-type"] == "image/png"
    assert png.content == fake_diagnosis.tiny_png()
    md = client.get(f"/diagnoses/{did}/files/report.md")
    assert md.headers["content-type"].startswith("text/markdown") and md.text.startswith("# Diagnosis")
    assert client.get(f"/diagnoses/{did}/files/nope.png").status_code == 404


def test_curves_csv_has_one_row_per_point_and_units_in_the_header(client, worker):
    did = submit(client)
    assert client.get(f"/diagnoses/{did}/curves.csv").status_code == 409  # queued: no result yet
    worker.run_once()
    r = client.get(f"/diagnoses/{did}/curves.csv")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    assert f'filename="{did}-curves.csv"' in r.headers["content-disposition"]
    rows = list(csv.reader(io.StringIO(r.text)))
    assert rows[0] == ["test_id", "strain [-]", "measured_Pa", "baseline_Pa", "extended_Pa"]
    assert len(rows) == 1 + 6 and rows[2] == ["A", "0.05", "1000.0", "900.0", "990.0"]
    assert [r[0] for r in rows[1:]] == ["A"] * 3 + ["B"] * 3


def test_pages_list_and_show_a_diagnosis(client, worker):
    did = submit(client)
    index = client.get("/").text
    assert f'href="/ui/diagnoses/{did}"' in index and "gel.csv" in index
    running = client.get(f"/ui/diagnoses/{did}").text
    assert 'http-equiv="refresh"' in running and "queued" in running
    worker.run_once()
    page = client.get(f"/ui/diagnoses/{did}").text
    assert 'http-equiv="refresh"' not in page and "Cause: strain_stiffening" in page
    assert f'href="/diagnoses/{did}/report"' in page and f'href="/diagnoses/{did}/curves.csv"' in page
    assert "stiffens_late" in page and "<td>adhesion</td>" in page
    svg = client.get(f"/ui/diagnoses/{did}/curves.svg")
    assert svg.status_code == 200 and svg.headers["content-type"].startswith("image/svg+xml") and "<svg" in svg.text


def test_writes_need_the_token_reads_follow_the_setting_and_bodies_are_bounded(settings, worker, fake):
    from fastapi.testclient import TestClient
    from pydantic import SecretStr

    from gelsweep.api.main import create_app

    token = {"Authorization": "Bearer tok"}
    with TestClient(
        create_app(settings.model_copy(update={"api_token": SecretStr("tok")}), Registry({"fake": fake}))
    ) as c:
        assert c.post("/diagnoses", json=body()).status_code == 401
        assert c.post("/diagnoses", json=body(), headers={"Authorization": "Bearer wrong"}).status_code == 401
        r = c.post("/diagnoses", json=body(), headers=token)
        assert r.status_code == 201
        did = r.json()["id"]
        for path in ("/diagnoses", f"/diagnoses/{did}", f"/ui/diagnoses/{did}"):
            assert c.get(path).status_code == 200, path
        schema = c.get("/openapi.json").json()
        assert schema["paths"]["/diagnoses"]["post"]["security"] == [{"bearer": []}]
    closed = settings.model_copy(
        update={"api_token": SecretStr("tok"), "read_requires_token": True, "max_body_bytes": 2000}
    )
    with TestClient(create_app(closed, Registry({"fake": fake}))) as c:
        for path in (
            "/diagnoses",
            f"/diagnoses/{did}",
            f"/diagnoses/{did}/report",
            f"/diagnoses/{did}/curves.csv",
            f"/ui/diagnoses/{did}",
        ):
            assert c.get(path).status_code == 401, path
        assert c.get(f"/diagnoses/{did}", headers=token).status_code == 200
        big = body(text=CSV + "A,0.2,3.0\n" * 300)
        r = c.post("/diagnoses", json=big, headers=token)
        assert r.status_code == 413 and "GELSWEEP_MAX_BODY_BYTES" in r.json()["detail"]


def test_the_engine_child_process_runs_a_diagnosis(client, app, settings, fake):
    """engine_process on: the runner runs in the spawned child; progress and the result come back over the pipe."""
    w = Worker(
        app.state.db,
        settings.model_copy(update={"engine_process": True}),
        Registry({"fake": fake}),
        diagnosis_runner="fake_diagnosis:execute_in_child",
    )
    try:
        did = submit(client)
        messages = []
        beat = threading.Thread(target=lambda: messages.append(w.run_once()))
        beat.start()
        beat.join(120)
        assert messages == [True]
        d = client.get(f"/diagnoses/{did}").json()
        assert d["status"] == "done" and d["result"]["cause"] == "strain_stiffening", d
        assert d["report_files"] == ["diagnosis.json", "plots/fit.png", "report.md"]
        bad = submit(client, seed_offset=13)
        w.run_once()
        assert client.get(f"/diagnoses/{bad}").json()["error"] == "RuntimeError: calibration diverged (fake)"
    finally:
        w.stop(timeout=0)
    with app.state.db.session() as s:
        assert s.scalar(select(DiagnosisFile.size).where(DiagnosisFile.name == "plots/fit.png")) == len(
            fake_diagnosis.tiny_png()
        )


@pytest.fixture
def api(client):
    from gelsweep.api.client import Client

    c = Client("http://testserver")
    c.http = client
    return c


def test_client_round_trip(api, worker, tmp_path):
    from gelsweep.api.client import ServiceError

    path = tmp_path / "gel.csv"
    path.write_text(CSV)
    did = api.submit_diagnosis(path, {"seeds": 3})
    assert api.diagnosis(did)["status"] == "queued" and api.diagnosis(did)["source"] == "gel.csv"
    with pytest.raises(TimeoutError):
        api.wait_diagnosis(did, timeout=0.05, poll_s=0.01)
    worker.run_once()
    d = api.wait_diagnosis(did, timeout=5, poll_s=0.01)
    assert d["status"] == "done" and d["result"]["cause"] == "strain_stiffening" and d["options"]["seeds"] == 3
    assert api.diagnosis_curves(did).splitlines()[0] == "test_id,strain [-],measured_Pa,baseline_Pa,extended_Pa"
    assert api.diagnosis_file(did).startswith(b"# Diagnosis")
    assert [x["id"] for x in api.diagnoses()] == [did]
    text_id = api.submit_diagnosis(CSV)  # text, not a path: the format is guessed
    assert api.diagnosis(text_id)["measured_format"] == "csv" and api.diagnosis(text_id)["source"] == "text"
    json_id = api.submit_diagnosis('{"tests": [{"id": "J", "strain": [0, 0.1], "stress_Pa": [0, 5]}]}')
    assert api.diagnosis(json_id)["measured_format"] == "json"
    with pytest.raises(ServiceError) as e:
        api.submit_diagnosis(path, {"seeds": 0})
    assert e.value.status == 422 and "options.seeds" in str(e.value)
    with pytest.raises(ServiceError) as e:
        api.diagnosis("nope")
    assert e.value.status == 404


def test_cli_submit_diagnosis_and_status(api, worker, tmp_path, monkeypatch):
    import json

    from click.testing import CliRunner

    import gelsweep.api.cli as cli

    monkeypatch.setattr(cli, "Client", lambda url, token=None: api)
    monkeypatch.setattr(api, "close", lambda: None)
    path = tmp_path / "gel.csv"
    path.write_text(CSV)
    run = CliRunner().invoke
    r = run(
        cli.main,
        [
            "submit-diagnosis",
            str(path),
            "--option",
            "seeds=3",
            "--option",
            "holdout=B",
            "--option",
            "fixed.particles=120",
            "--option",
            "candidates=adhesion,viscous",
            "--calibrate",
            "modulus=2e3,8e4",
            "--calibrate",
            "friction=0.1,0.9",
        ],
    )
    assert r.exit_code == 0, r.output
    did = r.output.strip()
    d = api.diagnosis(did)
    assert (
        d["options"]["seeds"] == 3 and d["options"]["holdout"] == ["B"] and d["options"]["fixed"] == {"particles": 120}
    )
    assert d["options"]["calibrate"] == {"modulus": [2e3, 8e4], "friction": [0.1, 0.9]}
    assert d["options"]["candidates"] == ["adhesion", "viscous"]
    status = json.loads(run(cli.main, ["diagnosis-status", did]).output)
    assert status["status"] == "queued" and "finding" not in status
    assert status["links"]["report"] == f"http://testserver/diagnoses/{did}/report"
    worker.run_once()
    status = json.loads(run(cli.main, ["diagnosis-status", did]).output)
    assert status["status"] == "done" and status["finding"]["cause"] == "strain_stiffening"
    assert status["finding"]["parameters"] == {"modulus": 2.5e4, "stiffening": 3.0}
    stdin = run(cli.main, ["submit-diagnosis", "-", "--format", "csv"], input=CSV)
    assert stdin.exit_code == 0 and api.diagnosis(stdin.output.strip())["measured_format"] == "csv"
    bad = run(cli.main, ["submit-diagnosis", str(path), "--option", "seeds=0"])
    assert bad.exit_code == 1 and "options.seeds" in bad.output
    for args in (["--calibrate", "modulus=1"], ["--calibrate", "=1,2"], ["--option", "seeds"]):
        bad = run(cli.main, ["submit-diagnosis", str(path), *args])
        assert bad.exit_code == 2, (args, bad.output)
    assert run(cli.main, ["diagnosis-status", "nope"]).exit_code == 1
