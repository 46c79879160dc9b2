"""The Python client against the app (TestClient is an httpx.Client, so the client's calls run unchanged)."""

import pytest

from gelsweep.api.client import Client, ServiceError, load_spec


@pytest.fixture
def api(client):
    c = Client("http://testserver")
    c.http = client
    return c


def test_submit_wait_results_curves(api, worker, tmp_path):
    spec = tmp_path / "s.yaml"
    spec.write_text("scenario: fake\nsweep:\n  cor: [0.2, 0.6]\nseeds: 1\n")
    sid = api.submit(spec)
    worker.run_once()
    assert api.wait(sid, progress=False, poll_s=0.01, timeout_s=5)["status"] == "done"
    rows = api.results(sid)
    assert [(r["cor"], r["modulus_Pa"]) for r in rows] == [(0.2, 200.0), (0.6, 600.0)]
    curves = api.curves(sid)
    assert curves[f"{sid}-0001"] == {"strain": [0.0, 0.01, 0.02], "stress_Pa": [0.0, 6.0, 12.0]}
    assert api.csv(sid).splitlines()[0].startswith("case_id,status,cached,seed,cor [-]")


def test_rejection_names_the_field(api):
    with pytest.raises(ServiceError) as e:
        api.submit({"scenario": "fake", "sweep": {"cor": [0.2, 1.5]}})
    assert e.value.status == 422 and "sweep.cor.1" in str(e.value)


def test_wait_times_out(api):
    sid = api.submit({"scenario": "fake"})
    with pytest.raises(TimeoutError):
        api.wait(sid, progress=False, poll_s=0.01, timeout_s=0.05)


def test_load_spec_reads_yaml_json_and_text(tmp_path):
    (tmp_path / "a.json").write_text('{"scenario": "fake", "seeds": 2}')
    assert load_spec(tmp_path / "a.json") == {"scenario": "fake", "seeds": 2}
    assert load_spec(str(tmp_path / "a.json"))["seeds"] == 2
    assert load_spec("scenario: fake\nbase: {cor: 0.5}\n") == {"scenario": "fake", "base": {"cor": 0.5}}
    with pytest.raises(ValueError):
        load_spec("- a\n- b\n")
