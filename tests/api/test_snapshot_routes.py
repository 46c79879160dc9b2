"""A study's `snapshots: N`: validated, stored, batched and cached apart, kept per case, bounded in size.

The engine is a stand-in (SnapFake) that writes a case's files where the active snapshot
request says, as gelsweep.engine.snapshots does, so the worker's side runs in milliseconds; the real
engine through a real server is tests/e2e/test_e2e_snapshots.py.
"""

from __future__ import annotations

import zipfile

import pytest
from fake_scenario import FakeScenario
from fastapi.testclient import TestClient

from gelsweep.api.main import create_app
from gelsweep.api.registry import Registry
from gelsweep.api.settings import Settings
from gelsweep.api.snapshots import SnapshotStore, default_root
from gelsweep.api.worker import Worker
from gelsweep.db.models import Case

BASE = {"scenario": "snapfake", "base": {"cor": 0.5}}


class SnapFake(FakeScenario):
    """The fake, taking snapshots: ``frames`` files of ``nbytes`` each per case, and a .pvd."""

    name = "snapfake"
    takes_snapshots = True

    def __init__(self, nbytes: int = 100, frames: int = 2):
        super().__init__()
        self.nbytes, self.frames, self.requests = nbytes, frames, []

    def run(self, cases, device="cpu", progress=None):
        from gelsweep.engine import snapshots

        req = snapshots.active()
        self.requests.append(None if req is None else req.every)
        if req is not None:
            for c in cases:
                folder = snapshots.case_folder(req.folder, c.id)
                folder.mkdir(parents=True, exist_ok=True)
                names = [f"particles_{k:05d}.vtu" for k in range(self.frames)]
                for n in names:
                    (folder / n).write_bytes(b"x" * self.nbytes)
                snapshots.write_pvd(folder / "particles.pvd", [(0.1 * k, n) for k, n in enumerate(names)])
        return super().run(cases, device=device, progress=progress)


@pytest.fixture
def snap_settings(tmp_path):
    return Settings(
        database_url=f"sqlite:///{tmp_path / 'test.db'}",
        max_cases=100,
        lease_s=5,
        heartbeat_s=0.05,
        poll_s=0.05,
        worker=False,
        worker_id="test-worker",
        engine_process=False,
        snapshot_dir=tmp_path / "snaps",
        max_snapshot_bytes=10_000,
    )


class make:
    """The app on its own TestClient, and (``.worker``, once the app has started) a worker driven by hand."""

    def __init__(self, settings, scen):
        self.settings, self.scen = settings, scen
        self.app = create_app(settings, Registry({"fake": FakeScenario(), "snapfake": scen}))

    def __iter__(self):  # `app, w = make(...)`: w is this object; its run_once needs the started app
        return iter((self.app, self))

    def run_once(self):
        if not hasattr(self, "_w"):
            self._w = Worker(
                self.app.state.db, self.settings, Registry({"fake": FakeScenario(), "snapfake": self.scen})
            )
        return self._w.run_once()


def submit(c, spec) -> tuple[str, str]:
    r = c.post("/studies", json=spec)
    assert r.status_code == 202, r.text
    sid = r.json()["id"]
    return sid, c.get(f"/studies/{sid}/cases").json()["data"][0]["id"]


def drain(w):
    while w.run_once():
        pass


@pytest.mark.parametrize(
    "value, words",
    [
        (-1, "greater than or equal to 0"),
        (1.5, "integer"),
        (True, "integer"),
        (10**7, "less than or equal to 1000000"),
        ("2", "integer"),
    ],
)
def test_a_bad_snapshots_value_is_a_422_naming_the_field_and_nothing_is_stored(snap_settings, value, words):
    app, _ = make(snap_settings, SnapFake())
    with TestClient(app) as c:
        r = c.post("/studies", json={**BASE, "snapshots": value})
        assert r.status_code == 422
        (err,) = r.json()["detail"]
        assert err["loc"] == ["body", "snapshots"] and words in err["msg"].lower(), err
        assert c.get("/studies").json()["count"] == 0


def test_a_scenario_without_sample_points_refuses_snapshots(snap_settings):
    app, _ = make(snap_settings, SnapFake())
    with TestClient(app) as c:
        r = c.post("/studies", json={"scenario": "fake", "snapshots": 2})
        assert r.status_code == 422
        (err,) = r.json()["detail"]
        assert err["loc"] == ["body", "snapshots"] and "compression and extrusion" in err["msg"]
        assert c.get("/studies").json()["count"] == 0
        assert c.post("/studies", json={"scenario": "fake", "snapshots": 0}).status_code == 202  # 0: none


def test_intervals_batch_apart_a_result_without_snapshots_is_not_served_and_one_with_them_is_copied(snap_settings):
    scen = SnapFake()
    app, w = make(snap_settings, scen)
    store = SnapshotStore.from_settings(snap_settings)
    with TestClient(app) as c:
        s0, plain = submit(c, BASE)
        s3, three = submit(c, {**BASE, "snapshots": 3})
        assert c.get(f"/studies/{s3}").json()["spec"]["snapshots"] == 3  # stored with the study
        r = c.get(f"/cases/{three}/snapshots.zip")
        assert r.status_code == 404 and "yet: it is queued" in r.json()["detail"]
        with app.state.db.session() as s:  # the claim's batch key holds the interval
            keys = {cid: s.get(Case, cid).batch_key for cid in (plain, three)}
        assert keys == {plain: "fake:50", three: "fake:50|snapshots=3"}
        drain(w)
        # one batch per interval, though the parameters (and the fake's batch key) are the same
        assert scen.requests == [None, 3] and len(scen.runs) == 2
        assert c.get(f"/cases/{three}").json()["cached"] is False  # the cached result had no snapshots
        r = c.get(f"/cases/{plain}/snapshots.zip")
        assert r.status_code == 404 and "did not ask" in r.json()["detail"]
        r = c.get(f"/cases/{three}/snapshots.zip")
        assert r.status_code == 200 and r.headers["content-type"] == "application/zip"
        zpath = store.zip_path(s3, three)
        with zipfile.ZipFile(zpath) as z:
            assert sorted(z.namelist()) == ["particles.pvd", "particles_00000.vtu", "particles_00001.vtu"]
        assert r.content == zpath.read_bytes()

        s3b, again = submit(c, {**BASE, "snapshots": 3})
        s5, five = submit(c, {**BASE, "snapshots": 5})
        drain(w)
        assert c.get(f"/cases/{again}").json()["cached_from"] == three  # same interval: from the store
        assert c.get(f"/cases/{again}/snapshots.zip").content == zpath.read_bytes()
        assert c.get(f"/cases/{five}").json()["cached"] is False and scen.requests[-1] == 5  # another interval: run
        assert not any((snap_settings.snapshot_dir / ".incoming").iterdir())  # the batches' folders are removed

        store.remove(s3b, again)  # a donor whose files are gone is not a donor: the case runs
        s3c, third = submit(c, {**BASE, "snapshots": 3, "name": "x"})
        store.remove(s3, three)
        drain(w)
        assert c.get(f"/cases/{third}").json()["cached"] is False and scen.requests[-1] == 3
        assert c.get(f"/cases/{third}/snapshots.zip").status_code == 200


def test_a_case_over_the_size_limit_keeps_its_result_and_says_why_it_has_no_snapshots(snap_settings):
    scen = SnapFake(nbytes=6000)  # two files of 6000 bytes and a .pvd, over 10,000
    app, w = make(snap_settings, scen)
    with TestClient(app) as c:
        sid, cid = submit(c, {**BASE, "snapshots": 1})
        drain(w)
        assert c.get(f"/cases/{cid}").json()["status"] == "done"
        r = c.get(f"/cases/{cid}/snapshots.zip")
        assert r.status_code == 404
        assert "over the limit of 10000 bytes per case (GELSWEEP_MAX_SNAPSHOT_BYTES)" in r.json()["detail"]
        assert "over the limit" in c.get(f"/ui/cases/{cid}").text
        assert not SnapshotStore.from_settings(snap_settings).zip_path(sid, cid).exists()


def test_a_case_cancelled_while_running_keeps_no_snapshots(snap_settings):
    scen = SnapFake()
    app, w = make(snap_settings, scen)
    with TestClient(app) as c:
        sid, cid = submit(c, {**BASE, "snapshots": 2})
        run = scen.run

        def cancel_then_run(cases, **kw):  # the study is cancelled while its batch runs
            assert c.post(f"/studies/{sid}/cancel").status_code == 200
            return run(cases, **kw)

        scen.run = cancel_then_run
        drain(w)
        r = c.get(f"/cases/{cid}/snapshots.zip")
        assert r.status_code == 404 and "cancelled" in r.json()["detail"]
        assert not (snap_settings.snapshot_dir / sid).exists()


def test_delete_removes_the_study_s_snapshot_files_only(snap_settings):
    app, w = make(snap_settings, SnapFake())
    with TestClient(app) as c:
        gone, _ = submit(c, {**BASE, "snapshots": 2})
        kept, kept_case = submit(c, {**BASE, "snapshots": 2, "base": {"cor": 0.7}})
        drain(w)
        assert (snap_settings.snapshot_dir / gone).is_dir()
        assert c.delete(f"/studies/{gone}").status_code == 200
        assert not (snap_settings.snapshot_dir / gone).exists()
        assert c.get(f"/cases/{kept_case}/snapshots.zip").status_code == 200


def test_the_snapshot_folder_defaults_beside_the_sqlite_file(tmp_path):
    assert default_root(f"sqlite:///{tmp_path / 'store.db'}") == tmp_path / "store-snapshots"
    assert default_root("postgresql+psycopg://u@h/g") == default_root("sqlite://") == default_root("sqlite:///:memory:")
