"""Packings come with the study or from the operator's folder, never from a path; particle budgets
per case, per study and per worker batch. Everything is refused before anything is stored."""

from __future__ import annotations

import pytest
from fake_scenario import FakeScenario
from fastapi.testclient import TestClient

from gelsweep.api.main import create_app
from gelsweep.api.registry import Registry
from gelsweep.api.worker import Worker
from gelsweep.engine import scenarios
from gelsweep.engine.params import Param

SECRET = "s3cr3t-line-of-a-server-file"
PACKING = "x,y,r\n1e-3,1e-3,2e-4\n2e-3,1e-3,2e-4\n3e-3,1e-3,2e-4\n"
TINY = {"width": 4e-3, "height": 3e-3}


class PackingFake(FakeScenario):
    """The fake scenario with a packing parameter; it records the inputs the worker gives it."""

    name = "fakepack"
    params = FakeScenario.params + (Param("packing", "", "-", "packing name", str),)

    def __init__(self):
        super().__init__()
        self.inputs = []

    def implied_particles(self, p):
        return p["particles"]

    def run(self, cases, device="cpu", progress=None):
        self.inputs += [(c.params["packing"], dict(c.inputs)) for c in cases]
        return super().run(cases, device, progress)


@pytest.fixture
def folder(tmp_path):
    d = tmp_path / "packings"
    d.mkdir()
    (d / "lab.csv").write_text(PACKING)
    (tmp_path / "secret.csv").write_text(f"x,y,r\n{SECRET},1,1\n")
    (d / "escape.csv").symlink_to(tmp_path / "secret.csv")
    return d


def make_client(settings, **over):
    reg = Registry({"compression": scenarios.get("compression"), "fakepack": PackingFake(), "fake": FakeScenario()})
    return TestClient(create_app(settings.model_copy(update=over), reg))


def post(c, spec):
    return c.post("/studies", json=spec)


def stored(c) -> int:
    return c.get("/studies").json()["count"]


@pytest.mark.parametrize("with_folder", [False, True])
def test_a_server_path_is_never_read_and_its_existence_never_told(settings, folder, tmp_path, with_folder):
    over = {"packing_dir": folder} if with_folder else {}
    with make_client(settings, **over) as c:
        answers = []
        for value in (
            str(tmp_path / "secret.csv"),
            str(tmp_path / "missing.csv"),
            "../secret.csv",
            "/etc/passwd",
            "escape.csv",
            "nope.csv",
        ):
            r = post(c, {"scenario": "compression", "base": {**TINY, "packing": value}})
            assert r.status_code == 422, r.text
            assert SECRET not in r.text
            (err,) = r.json()["detail"]
            assert err["loc"] == ["body", "base", "packing"]
            answers.append(err["msg"].replace(repr(value), "NAME"))
        # a file that exists and one that does not read alike; so do the names outside the folder
        assert answers[0] == answers[1] == answers[2] == answers[3]
        assert answers[4] == answers[5]
        assert stored(c) == 0


def test_an_uploaded_packing_is_parsed_stored_with_the_study_and_labelled_by_its_content(settings):
    with make_client(settings) as c:
        r = post(c, {"scenario": "compression", "base": {**TINY, "packing": "mine"}, "packings": {"mine": PACKING}})
        assert r.status_code == 202, r.text
        study = c.get(r.json()["url"]).json()
        assert study["spec"]["packings"] == {"mine": PACKING}
        (case,) = c.get(f"{r.json()['url']}/cases").json()["data"]
        assert case["params"]["packing"].startswith("mine@sha256:")
        other = post(
            c,
            {
                "scenario": "compression",
                "base": {**TINY, "packing": "mine"},
                "packings": {"mine": PACKING.replace("3e-3", "3.5e-3")},
            },
        ).json()
        (case2,) = c.get(f"{other['url']}/cases").json()["data"]
        assert case2["params"]["packing"] != case["params"]["packing"]  # the cache tells contents apart
        hashes = [c.get(f"/cases/{x['id']}").json()["params_hash"] for x in (case, case2)]
        assert hashes[0] != hashes[1]


@pytest.mark.parametrize(
    "text,words",
    [
        (f"x,y,r\n{SECRET},1,1\n", "row 2"),
        (f"{SECRET}\n", "missing column"),
        ("x,y,r\n1,1,1\n", "outside the box"),
    ],
)
def test_a_bad_upload_is_a_422_naming_it_without_its_content(settings, text, words):
    with make_client(settings) as c:
        r = post(c, {"scenario": "compression", "base": {**TINY, "packing": "p"}, "packings": {"p": text}})
        assert r.status_code == 422 and words in r.text and SECRET not in r.text, r.text
        assert stored(c) == 0


def test_a_cell_packing_without_its_cell_is_a_422_and_a_whole_one_is_stored(settings):
    # the periodic cell reads the cell's sides from its packing: an x,y,r file without them is
    # refused at submission (nothing stored), not left to fail when a worker runs it
    reg = Registry({"periodic": scenarios.get("periodic")})
    cell = "x,y,r,cell_lx,cell_ly,cell_xy\n" + "".join(
        f"{x},{y},2e-4,4e-3,4e-3,0\n" for x in (5e-4, 1.5e-3, 2.5e-3, 3.5e-3) for y in (5e-4, 1.5e-3, 2.5e-3, 3.5e-3)
    )
    with TestClient(create_app(settings, reg)) as c:
        r = post(c, {"scenario": "periodic", "base": {"packing": "p"}, "packings": {"p": PACKING}})
        assert r.status_code == 422 and "packing 'p'" in r.text and "cell_lx" in r.text, r.text
        assert stored(c) == 0
        assert post(c, {"scenario": "periodic", "base": {"packing": "p"}, "packings": {"p": cell}}).status_code == 202


def test_packings_over_the_size_limit_are_refused(settings):
    with make_client(settings, max_packing_bytes=len(PACKING) + 10) as c:
        r = post(
            c, {"scenario": "compression", "base": {**TINY, "packing": "a"}, "packings": {"a": PACKING, "b": PACKING}}
        )
        assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "packings", "b"], r.text
        assert stored(c) == 0


def test_a_packing_from_the_operator_folder_is_read_at_submission_and_stored(settings, folder):
    with make_client(settings, packing_dir=folder) as c:
        r = post(c, {"scenario": "compression", "base": TINY, "sweep": {"packing": ["lab.csv"]}})
        assert r.status_code == 202, r.text
        (folder / "lab.csv").write_text("changed")  # the study runs as submitted
        assert c.get(r.json()["url"]).json()["spec"]["packings"] == {"lab.csv": PACKING}


def test_the_worker_hands_the_stored_text_to_the_engine_and_never_a_path(settings, tmp_path):
    from gelsweep.db.models import Case

    with make_client(settings) as c:
        app = c.app
        fake = app.state.registry.get("fakepack")
        sid = post(c, {"scenario": "fakepack", "base": {"packing": "p"}, "packings": {"p": PACKING}}).json()["id"]
        w = Worker(app.state.db, settings, app.state.registry)
        assert w.run_once()
        ((label, inputs),) = fake.inputs
        assert label.startswith("p@sha256:") and inputs == {"packing": PACKING}
        assert c.get(f"/cases/{sid}-0000").json()["status"] == "done"
        # a case whose parameter is a path (stored before packings were checked): failed, never run
        sid2 = post(
            c, {"scenario": "fakepack", "base": {"packing": "p", "particles": 60}, "packings": {"p": PACKING}}
        ).json()["id"]
        with app.state.db.session() as s:
            case = s.get(Case, f"{sid2}-0000")
            case.params = {**case.params, "packing": str(tmp_path / "secret.csv")}
            s.commit()
        assert w.run_once()
        assert len(fake.inputs) == 1
        r = c.get(f"/cases/{sid2}-0000").json()
        assert r["status"] == "failed" and "paths are not read" in r["error"]


def test_a_case_implying_too_many_particles_is_a_422_naming_the_parameters(settings):
    with make_client(settings) as c:
        # radius 1e-7 m in the default 20 mm × 10 mm box: ~4·10⁹ particles (the 30 GiB MemoryError)
        r = post(c, {"scenario": "compression", "base": {"radius": 1e-7}})
        assert r.status_code == 422, r.text
        (err,) = r.json()["detail"]
        assert err["loc"] == ["body", "base", "radius"] and "GELSWEEP_MAX_CASE_PARTICLES" in err["msg"]
        r = post(c, {"scenario": "compression", "sweep": {"radius": [2e-4, 1e-6]}, "seeds": 3})
        assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "sweep", "radius", 1], r.text
        assert stored(c) == 0


def test_a_study_implying_too_many_particles_in_all_is_a_422(settings):
    # the default compression case implies 1021 particles; 10 seeds imply 10 210
    with make_client(settings, max_study_particles=10_000) as c:
        r = post(c, {"scenario": "compression", "seeds": 10})
        assert r.status_code == 422, r.text
        (err,) = r.json()["detail"]
        assert err["loc"] == ["body", "seeds"] and "10210 particles" in err["msg"]
        assert post(c, {"scenario": "compression", "seeds": 9}).status_code == 202
        assert stored(c) == 1


def test_the_worker_splits_a_batch_over_its_memory_budget_and_fails_a_case_alone_over_it(settings):
    from gelsweep.engine.genesis import BYTES_PER_PARTICLE

    budget = 250 * BYTES_PER_PARTICLE  # two cases of 100 particles fit, three do not
    with make_client(settings, worker_memory_bytes=budget) as c:
        app = c.app
        fake = app.state.registry.get("fakepack")
        sid = post(c, {"scenario": "fakepack", "base": {"particles": 100}, "seeds": 5}).json()["id"]
        big = post(c, {"scenario": "fakepack", "base": {"particles": 300}}).json()["id"]
        w = Worker(app.state.db, settings.model_copy(update={"worker_memory_bytes": budget}), app.state.registry)
        while w.run_once():
            pass
        assert [len(b) for b in fake.runs] == [2, 2, 1]
        assert c.get(f"/studies/{sid}").json()["counts"]["done"] == 5
        r = c.get(f"/cases/{big}-0000").json()
        assert r["status"] == "failed" and "memory budget" in r["error"] and r["attempts"] == 1


def test_a_diagnosis_may_not_name_a_packing_path(client, tmp_path):
    (tmp_path / "secret.csv").write_text(f"x,y,r\n{SECRET},1,1\n")
    r = client.post(
        "/diagnoses",
        json={
            "measured": {"format": "csv", "text": "strain [-],stress [Pa]\n0,0\n0.01,10\n"},
            "options": {"fixed": {"packing": str(tmp_path / "secret.csv")}},
        },
    )
    assert r.status_code == 422 and SECRET not in r.text, r.text
    assert ["body", "options", "fixed", "packing"] in [e["loc"] for e in r.json()["detail"]]


@pytest.mark.parametrize(
    "base,loc,words",
    [
        ({"particles": 1.5}, ["body", "base", "particles"], "whole number"),
        ({"particles": 2400}, ["body", "base", "particles"], "153 % of the"),  # discs covering 153 % of the box
    ],
)
def test_nonsense_counts_are_a_422_naming_the_parameter(settings, base, loc, words):
    with make_client(settings) as c:
        r = post(c, {"scenario": "compression", "base": base})
        assert r.status_code == 422, r.text
        (err,) = r.json()["detail"]
        assert err["loc"] == loc and words in err["msg"], err
        assert stored(c) == 0
