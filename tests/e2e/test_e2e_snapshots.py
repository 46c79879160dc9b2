"""Snapshots through the service: a study that asks keeps a zip of VTK files per case, downloadable.

A real `serve` (worker, engine child process) and the real compression engine at a tiny size
(one case of 60 discs). The zip is read back with meshio (through gelsweep.engine.snapshots.read_series):
every snapshot holds the case's particle count. A study without snapshots answers 404 with the
reason; an identical case asked again with snapshots runs again (the cached result has none),
and once more is served from the store with a copy of the zip; deleting a study removes its
files.
"""

from __future__ import annotations

import io
import xml.etree.ElementTree as ET
import zipfile

import httpx
import pytest
from e2e_support import Server

from gelsweep.api.client import Client, ServiceError

SPEC = {
    "scenario": "compression",
    "name": "e2e snapshots",
    "base": {"particles": 60, "width": 6e-3, "platen_speed": 1e-2, "strain_increment": 5e-3, "cor": 0.5},
    "tags": ["e2e"],
}
EVERY = 4  # curve samples between snapshots [-]


@pytest.fixture(scope="module")
def snap_server(engine_runs, tmp_path_factory):
    d = tmp_path_factory.mktemp("e2e-snapshots")
    s = Server(d / "gelsweep.db", d / "server.log", GELSWEEP_SNAPSHOT_DIR=str(d / "snaps")).start()
    s.snap_dir = d / "snaps"
    yield s
    s.stop()


def run_study(c: Client, spec: dict) -> dict:
    sid = c.submit(spec)
    st = c.wait(sid, progress=False, poll_s=0.2, timeout_s=300)
    assert st["status"] == "done", st
    (case,) = c.http.get(f"/studies/{sid}/cases").json()["data"]
    return {"sid": sid, "case": c.case(case["id"])}


def test_snapshots_are_kept_per_case_served_from_the_cache_and_deleted_with_the_study(snap_server, tmp_path):
    from gelsweep.engine.snapshots import read_series

    with Client(snap_server.url) as c:
        plain = run_study(c, SPEC)
        with pytest.raises(ServiceError) as e:
            c.snapshots(plain["case"]["id"], tmp_path / "none.zip")
        assert e.value.status == 404 and "did not ask" in str(e.value.detail)
        assert not (tmp_path / "none.zip").exists()

        # the same case with snapshots: the cached result (without them) must not be served
        first = run_study(c, {**SPEC, "snapshots": EVERY})
        case = first["case"]
        assert case["cached"] is False
        path = c.snapshots(case["id"], tmp_path / "first.zip")
        with zipfile.ZipFile(path) as z:
            names = z.namelist()
            z.extractall(tmp_path / "first")
        vtus = sorted(n for n in names if n.endswith(".vtu"))
        assert "particles.pvd" in names and len(vtus) >= 2, names
        listed = [ds.get("file") for ds in ET.parse(tmp_path / "first" / "particles.pvd").getroot().iter("DataSet")]
        assert sorted(listed) == vtus  # the series names every file of the zip
        series = read_series(tmp_path / "first" / "particles.pvd")
        n = case["metrics"]["particle_count"]
        assert n > 0 and all(len(m.points) == n for _, m in series)
        assert all(m.point_data["radius_m"].shape == (n,) for _, m in series)
        times = [t for t, _ in series]
        assert times == sorted(times) and times[-1] > times[0]

        page = httpx.get(f"{snap_server.url}/ui/cases/{case['id']}").text
        assert f'href="/cases/{case["id"]}/snapshots.zip"' in page
        assert "snapshots.zip" not in httpx.get(f"{snap_server.url}/ui/cases/{plain['case']['id']}").text

        # asked once more with the same interval: served from the store, with its own copy of the zip
        again = run_study(c, {**SPEC, "snapshots": EVERY})
        assert again["case"]["cached"] is True and again["case"]["cached_from"] == case["id"]
        copy = c.snapshots(again["case"]["id"], tmp_path / "again.zip")
        assert copy.read_bytes() == path.read_bytes()

        # deleting a study removes its files; the copy of the other study stays
        assert (snap_server.snap_dir / first["sid"]).is_dir()
        c.delete(first["sid"])
        assert not (snap_server.snap_dir / first["sid"]).exists()
        with zipfile.ZipFile(io.BytesIO(c.snapshots(again["case"]["id"], tmp_path / "kept.zip").read_bytes())) as z:
            assert z.testzip() is None
        c.delete(again["sid"])
        assert not (snap_server.snap_dir / again["sid"]).exists()
        assert [p.name for p in snap_server.snap_dir.iterdir() if p.name != ".incoming"] == []
        assert not any((snap_server.snap_dir / ".incoming").glob("*"))  # the batches' folders are gone too


def test_a_batch_split_over_engine_processes_keeps_every_case_s_snapshots(engine_runs, tmp_path):
    """GELSWEEP_ENGINE_JOBS=2: each child writes its own cases' files into the batch's folder."""
    from gelsweep.engine.snapshots import read_series

    s = Server(
        tmp_path / "gelsweep.db",
        tmp_path / "server.log",
        GELSWEEP_ENGINE_JOBS="2",
        GELSWEEP_SNAPSHOT_DIR=str(tmp_path / "snaps"),
    ).start()
    try:
        with Client(s.url) as c:
            spec = {
                **SPEC,
                "base": {k: v for k, v in SPEC["base"].items() if k != "cor"},
                "sweep": {"cor": [0.3, 0.9]},
                "snapshots": EVERY,
            }
            sid = c.submit(spec)
            assert c.wait(sid, progress=False, poll_s=0.2, timeout_s=300)["status"] == "done"
            cases = c.http.get(f"/studies/{sid}/cases").json()["data"]
            assert len(cases) == 2
            for case in cases:
                full = c.case(case["id"])
                assert full["metrics"]["batch_size"] == 1  # the batch of two was split over the two children
                with zipfile.ZipFile(c.snapshots(case["id"], tmp_path / f"{case['id']}.zip")) as z:
                    z.extractall(tmp_path / case["id"])
                series = read_series(tmp_path / case["id"] / "particles.pvd")
                assert len(series) >= 2
                assert all(len(m.points) == full["metrics"]["particle_count"] for _, m in series)
    finally:
        s.stop()
