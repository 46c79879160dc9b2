"""The /studies routes through FastAPI's TestClient on a temporary SQLite file (fake scenario)."""

import pytest

COR_SWEEP = {"scenario": "fake", "name": "cor", "sweep": {"cor": [0.2, 0.6, 1.0]}, "tags": ["t1"]}


def n_studies(client) -> int:
    return client.get("/studies").json()["count"]


def n_cases(app) -> int:
    from sqlalchemy import func, select

    from gelsweep.db.models import Case

    with app.state.db.session() as s:
        return s.scalar(select(func.count()).select_from(Case))


def test_submit_returns_202_with_location_and_queued_cases(client):
    r = client.post("/studies", json=COR_SWEEP)
    assert r.status_code == 202
    sid = r.json()["id"]
    assert r.headers["location"] == f"/studies/{sid}"
    s = client.get(f"/studies/{sid}").json()
    assert (s["status"], s["case_count"], s["counts"]["queued"], s["progress"]) == ("queued", 3, 3, 0.0)
    cases = client.get(f"/studies/{sid}/cases").json()
    assert cases["count"] == 3 and [c["params"]["cor"] for c in cases["data"]] == [0.2, 0.6, 1.0]


@pytest.mark.parametrize(
    "body, loc",
    [
        ({"scenario": "nope"}, ["body", "scenario"]),
        ({"scenario": "fake", "sweep": {"cor": [0.2, 0.6, 1.5]}}, ["body", "sweep", "cor", 2]),
        ({"scenario": "fake", "base": {"cor": 1.5}}, ["body", "base", "cor"]),
        ({"scenario": "fake", "sweep": {"stiffness_ratio": [0]}}, ["body", "sweep", "stiffness_ratio", 0]),
        ({"scenario": "fake", "sweep": {"cor": []}}, ["body", "sweep", "cor"]),
        ({"scenario": "fake", "sweep": {"cor": {"start": 0.2, "stop": 1, "num": 0}}}, ["body", "sweep", "cor", "num"]),
        (
            {"scenario": "fake", "sweep": {"cor": {"start": 0.1, "stop": 1, "num": 11}, "friction": [0.1] * 10}},
            ["body", "sweep"],
        ),
        ({"scenario": "fake", "seeds": "two"}, ["body", "seeds"]),
        ({"scenario": "fake", "seeds": 0}, ["body", "seeds"]),
        ({"scenario": "fake", "combine": "cross"}, ["body", "combine"]),
        ({"scenario": "fake", "base": [1, 2]}, ["body", "base"]),
        ({"scenario": "fake", "tags": "a"}, ["body", "tags"]),
        ({"scenario": 3}, ["body", "scenario"]),
        ({"scenario": "fake", "colour": "red"}, ["body", "colour"]),
        ({}, ["body", "scenario"]),
    ],
)
def test_bad_spec_is_422_with_field_path_and_nothing_stored(client, app, body, loc):
    r = client.post("/studies", json=body)
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert detail[0]["loc"] == loc and detail[0]["msg"]
    assert n_studies(client) == 0 and n_cases(app) == 0


def test_malformed_json_is_422(client, app):
    r = client.post(
        "/studies", content=b'{"scenario": "fake", "seeds": }', headers={"content-type": "application/json"}
    )
    assert r.status_code == 422 and r.json()["detail"][0]["type"] == "json_invalid"
    assert n_studies(client) == 0 and n_cases(app) == 0


def test_limit_comes_from_settings(client, settings):
    assert settings.max_cases == 100
    assert (
        client.post(
            "/studies", json={"scenario": "fake", "sweep": {"cor": {"start": 0.1, "stop": 1, "num": 50}}, "seeds": 2}
        ).status_code
        == 202
    )
    r = client.post(
        "/studies", json={"scenario": "fake", "sweep": {"cor": {"start": 0.1, "stop": 1, "num": 51}}, "seeds": 2}
    )
    assert r.status_code == 422 and "102 cases" in r.json()["detail"][0]["msg"]


def test_list_filters_and_pages(client):
    a = client.post("/studies", json={**COR_SWEEP, "tags": ["x", "y"]}).json()["id"]
    b = client.post("/studies", json={**COR_SWEEP, "tags": ["y"]}).json()["id"]
    client.post(f"/studies/{b}/cancel")
    assert client.get("/studies").json()["count"] == 2
    assert [s["id"] for s in client.get("/studies", params={"tag": "x"}).json()["data"]] == [a]
    assert [s["id"] for s in client.get("/studies", params={"status": "cancelled"}).json()["data"]] == [b]
    assert client.get("/studies", params={"scenario": "other"}).json()["count"] == 0
    page = client.get("/studies", params={"limit": 1, "skip": 1}).json()
    assert page["count"] == 2 and len(page["data"]) == 1


def test_cancel_leaves_no_queued_cases(client, worker, fake):
    sid = client.post("/studies", json=COR_SWEEP).json()["id"]
    r = client.post(f"/studies/{sid}/cancel").json()
    assert r == {"id": sid, "status": "cancelled", "cancelled": 3}
    assert worker.run_once() is False and fake.runs == []


def test_results_json_and_csv_after_a_run(client, worker, fake):
    sid = client.post("/studies", json={**COR_SWEEP, "seeds": 2}).json()["id"]
    assert worker.run_once() and not worker.run_once()
    assert len(fake.runs) == 1 and len(fake.runs[0]) == 6  # one batch
    s = client.get(f"/studies/{sid}").json()
    assert s["status"] == "done" and s["progress"] == 1.0 and s["counts"]["done"] == 6
    t = client.get(f"/studies/{sid}/results").json()
    assert [(r["cor"], r["seed"], r["modulus_Pa"]) for r in t["rows"][:2]] == [(0.2, 0, 200.0), (0.2, 1, 400.0)]
    units = {c["name"]: c["unit"] for c in t["columns"]}
    assert units["cor"] == "-" and units["radius"] == "m" and units["modulus_Pa"] == "Pa"
    csv = client.get(f"/studies/{sid}/results", params={"format": "csv"})
    assert csv.headers["content-type"].startswith("text/csv")
    header = csv.text.splitlines()[0].split(",")
    assert "radius [m]" in header and "modulus_Pa" in header and "porosity [-]" in header
    assert len(csv.text.splitlines()) == 7
    curves = client.get(f"/studies/{sid}/results", params={"format": "csv", "table": "stress_strain"}).text.splitlines()
    assert curves[0] == "case_id,strain [-],stress_Pa" and len(curves) == 1 + 6 * 3
    assert curves[2].endswith(",0.01,2.0")


def test_case_route_and_404s(client, worker):
    sid = client.post("/studies", json=COR_SWEEP).json()["id"]
    worker.run_once()
    c = client.get(f"/cases/{sid}-0001").json()
    assert c["status"] == "done" and c["params"]["cor"] == 0.6 and c["metrics"]["modulus_Pa"] == 600.0
    assert c["series"]["stress_strain"]["stress_Pa"] == [0.0, 6.0, 12.0] and c["attempts"] == 1
    assert client.get("/cases/nope").status_code == 404
    assert client.get("/studies/nope").status_code == 404
    assert client.get("/studies/nope/results").status_code == 404
    assert client.get(f"/studies/{sid}/results", params={"table": "nope"}).status_code == 404
    assert client.get(f"/studies/{sid}/results", params={"format": "xml"}).status_code == 422


def test_scenarios_and_health(client):
    sc = client.get("/scenarios").json()
    assert [s["name"] for s in sc] == ["fake"]
    cor = next(p for p in sc[0]["params"] if p["name"] == "cor")
    assert cor["unit"] == "-" and cor["low"] == 0.0 and cor["high"] == 1.0 and cor["bounds"] == "(0, 1]"
    assert sc[0]["series_columns"] == {"stress_strain": ["strain", "stress_Pa"]}
    assert client.get("/scenarios/nope").status_code == 404
    h = client.get("/health").json()
    assert h["status"] == "ok" and h["database"] == "sqlite"


def test_openapi_lists_every_route_with_a_response_model(client):
    spec = client.get("/openapi.json").json()
    for path, method in [
        ("/studies", "post"),
        ("/studies", "get"),
        ("/studies/{study_id}", "get"),
        ("/studies/{study_id}/cancel", "post"),
        ("/studies/{study_id}/cases", "get"),
        ("/studies/{study_id}/results", "get"),
        ("/cases/{case_id}", "get"),
        ("/scenarios", "get"),
        ("/health", "get"),
    ]:
        ok = spec["paths"][path][method]["responses"]["202" if method == "post" and path == "/studies" else "200"]
        assert "$ref" in str(ok["content"]["application/json"]["schema"]), (path, method)
    assert client.get("/docs").status_code == 200
