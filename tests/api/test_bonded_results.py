"""A bonded compression's new metrics and series column reach the service's tables; an
unbonded case of the same study (and any result stored before bonds) has them blank."""

import pytest
from fastapi.testclient import TestClient

from gelsweep.api.main import create_app
from gelsweep.api.registry import Registry
from gelsweep.api.worker import Worker

# a CPU-sized unconfined compression (~60 discs) at a fast platen, as tests/engine/test_bonds.py's
TINY = {
    "width": 4e-3,
    "height": 3e-3,
    "platen_speed": 2e-3,
    "max_strain": 0.06,
    "strain_increment": 2e-3,
    "mode": "unconfined",
}


@pytest.fixture(scope="module")
def bonded_study(tmp_path_factory):
    from gelsweep.api.settings import Settings
    from gelsweep.engine import scenarios

    db = tmp_path_factory.mktemp("bonds") / "t.db"
    settings = Settings(database_url=f"sqlite:///{db}", worker=False, worker_id="t", engine_process=False)
    registry = Registry({"compression": scenarios.get("compression")})
    app = create_app(settings, registry)
    with TestClient(app) as client:
        spec = {"scenario": "compression", "base": TINY, "sweep": {"bond_modulus": [0.0, 3.9e3]}}
        sid = client.post("/studies", json=spec).json()["id"]
        while Worker(app.state.db, settings, registry).run_once():
            pass
        assert client.get(f"/studies/{sid}").json()["status"] == "done"
        yield client, sid


def test_case_table_has_the_bond_metrics_blank_for_the_unbonded_case(bonded_study):
    client, sid = bonded_study
    rows = client.get(f"/studies/{sid}/results?format=json").json()["rows"]
    loose, bonded = sorted(rows, key=lambda r: r["bond_modulus"])
    assert bonded["bonds_formed"] > 0 and bonded["bonds_broken"] >= 0 and "failure_strain" in bonded
    assert loose["bonds_formed"] is None and loose["failure_strain"] is None
    header = client.get(f"/studies/{sid}/results?format=csv").text.splitlines()[0].split(",")
    assert "failure_strain [-]" in header and "failure_stress_Pa" in header and "bonds_broken [-]" in header


def test_stress_strain_table_has_bonds_broken_next_to_the_stress(bonded_study):
    client, sid = bonded_study
    lines = client.get(f"/studies/{sid}/results?format=csv&table=stress_strain").text.splitlines()
    assert lines[0].split(",") == ["case_id", "strain [-]", "stress_Pa", "bonds_broken [-]"]
    by_case: dict[str, list[str]] = {}
    for line in lines[1:]:
        cid, _, _, nb = line.split(",")
        by_case.setdefault(cid, []).append(nb)
    assert len(by_case) == 2
    blank = [c for c, v in by_case.items() if all(x == "" for x in v)]
    counted = [c for c, v in by_case.items() if all(x.isdigit() for x in v)]
    assert len(blank) == 1 and len(counted) == 1
