"""Measured quantities keep their own names in the results tables; units come from the names."""

import pytest
from fastapi.testclient import TestClient

from gelsweep.api.client import Client
from gelsweep.api.main import create_app
from gelsweep.api.registry import Registry
from gelsweep.api.tables import unit_of
from gelsweep.api.worker import Worker

# a CPU-sized compression (~60 discs, 3 % strain), as tests/engine/test_compression.py's TINY
TINY = {"width": 4e-3, "height": 3e-3, "platen_speed": 2e-3, "max_strain": 0.03, "strain_increment": 2e-3}


@pytest.fixture(scope="module")
def compression_study(tmp_path_factory):
    """One real compression case run by the worker: its stored result and the app that serves it."""
    from gelsweep.api.settings import Settings
    from gelsweep.engine import scenarios

    db = tmp_path_factory.mktemp("names") / "t.db"
    settings = Settings(database_url=f"sqlite:///{db}", worker=False, worker_id="t", engine_process=False)
    registry = Registry({"compression": scenarios.get("compression")})
    app = create_app(settings, registry)
    with TestClient(app) as client:
        sid = client.post("/studies", json={"scenario": "compression", "base": {**TINY, "porosity": 0.3}}).json()["id"]
        Worker(app.state.db, settings, registry).run_once()
        assert client.get(f"/studies/{sid}").json()["status"] == "done"
        yield client, sid


def test_csv_has_no_duplicated_column_and_json_keeps_the_input(compression_study):
    client, sid = compression_study
    header = client.get(f"/studies/{sid}/results?format=csv").text.splitlines()[0].split(",")
    assert len(header) == len(set(header)), sorted(h for h in header if header.count(h) > 1)
    assert "porosity [-]" in header and "porosity_reached [-]" in header and "particle_count [-]" in header
    row = client.get(f"/studies/{sid}/results?format=json").json()["rows"][0]
    # the inputs stay the inputs: the target porosity and particles=0 (count from the porosity)
    assert row["porosity"] == 0.3 and row["particles"] == 0
    assert 0.05 < row["porosity_reached"] < 0.5 and row["porosity_reached"] != 0.3
    assert row["particle_count"] > 20 and row["water_content"] == 0.0 and row["water_content_used"] == 0.0


def _api(client) -> Client:
    api = Client("http://testserver")
    api.http = client
    return api


def test_client_rows_keep_the_input(compression_study):
    client, sid = compression_study
    row = _api(client).results(sid)[0]
    assert row["porosity"] == 0.3 and row["porosity_reached"] != 0.3 and row["particles"] == 0


def test_client_frame_keeps_the_input(compression_study):
    pd = pytest.importorskip("pandas")  # the client's optional dependency
    client, sid = compression_study
    frame = _api(client).results(sid, as_frame=True)
    assert isinstance(frame, pd.DataFrame) and not frame.columns.duplicated().any()
    # units in the column names, as in the CSV header (docs/outputs.md)
    assert frame.loc[0, "porosity [-]"] == 0.3 and frame.loc[0, "porosity_reached [-]"] != 0.3


def test_a_metric_named_as_a_parameter_gets_its_own_column(client, app, settings):
    # any scenario (a plugin, an old stored result) whose metric kept a parameter's name
    from fake_scenario import FakeScenario

    class Colliding(FakeScenario):
        def run(self, cases, device="cpu", progress=None):
            out = super().run(cases, device, progress)
            for r in out:
                r.metrics["particles"] = 7
            return out

    sid = client.post("/studies", json={"scenario": "fake", "base": {"particles": 40}}).json()["id"]
    Worker(app.state.db, settings, Registry({"fake": Colliding()})).run_once()
    header = client.get(f"/studies/{sid}/results?format=csv").text.splitlines()[0].split(",")
    assert len(header) == len(set(header)) and "particles_metric [-]" in header
    row = client.get(f"/studies/{sid}/results?format=json").json()["rows"][0]
    assert row["particles"] == 40 and row["particles_metric"] == 7


@pytest.mark.parametrize(
    "name,unit",
    [
        ("strain_rate_per_s", "1/s"),
        ("platen_speed_used_m_per_s", "m/s"),
        ("extrusion_rate_kg_per_s", "kg/s"),
        ("final_mean_speed_m_per_s", "m/s"),
        ("modulus_Pa", "Pa"),
        ("wall_time_s", "s"),
        ("flow_m3_s", "m3/s"),
        ("repose_angle_deg", "deg"),
        ("contacts_per_sample", "-"),
        ("porosity_reached", "-"),
        ("platen_speedup", "-"),
    ],
)
def test_unit_of_reads_rates_from_names(name, unit):
    assert unit_of(name) == unit
