"""The OpenAPI schema describes what the server does: zoned timestamps, documented error codes,
the scenario names a spec may give, 405 with the right Allow, token or not."""

from __future__ import annotations

from datetime import datetime

import pytest
from fastapi.testclient import TestClient
from pydantic import SecretStr

from gelsweep.api.main import create_app
from gelsweep.api.registry import Registry


def zoned(text: str) -> bool:
    return datetime.fromisoformat(text).tzinfo is not None


def test_timestamps_are_rfc3339_with_a_zone(client, worker):
    sid = client.post("/studies", json={"scenario": "fake"}).json()["id"]
    worker.run_once()
    study = client.get(f"/studies/{sid}").json()
    case = client.get(f"/cases/{sid}-0000").json()
    listed = client.get("/studies").json()["data"][0]
    stamps = [
        study["created_at"],
        study["finished_at"],
        case["created_at"],
        case["started_at"],
        case["finished_at"],
        case["heartbeat_at"],
        listed["created_at"],
    ]
    assert all(t and zoned(t) for t in stamps), stamps
    assert study["created_at"].endswith("Z")


def test_error_responses_are_in_the_schema(client):
    paths = client.get("/openapi.json").json()["paths"]
    assert {"400", "404", "503"} <= set(paths["/studies/{study_id}"]["get"]["responses"])
    assert {"400", "413", "422", "503"} <= set(paths["/studies"]["post"]["responses"])
    assert "404" not in paths["/studies"]["get"]["responses"]


def test_with_a_token_401_is_in_the_schema_of_every_guarded_operation(settings, fake):
    app = create_app(settings.model_copy(update={"api_token": SecretStr("t0ken")}), Registry({"fake": fake}))
    with TestClient(app) as c:
        paths = c.get("/openapi.json").json()["paths"]
    assert "401" in paths["/studies"]["post"]["responses"]
    assert "401" not in paths["/studies"]["get"]["responses"]


def test_the_schema_names_the_scenarios_and_an_empty_one_is_refused_as_it_says(client):
    prop = client.get("/openapi.json").json()["components"]["schemas"]["StudySpec"]["properties"]["scenario"]
    assert prop["enum"] == ["fake"] and prop["minLength"] == 1
    r = client.post("/studies", json={"scenario": ""})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "scenario"]


@pytest.mark.parametrize("token", [None, "t0ken"])
@pytest.mark.parametrize(
    "method,path,allow",
    [
        ("PUT", "/studies", "GET, POST"),
        ("TRACE", "/studies", "GET, POST"),
        ("PATCH", "/studies/x", "DELETE, GET"),  # DELETE is served since studies can be deleted
        ("PUT", "/health", "GET"),
        ("GET", "/studies/x/cancel", "POST"),
    ],
)
def test_a_method_the_path_does_not_serve_is_a_405_listing_the_ones_it_does(settings, fake, token, method, path, allow):
    app = create_app(
        settings.model_copy(update={"api_token": SecretStr(token) if token else None}), Registry({"fake": fake})
    )
    with TestClient(app) as c:
        r = c.request(method, path, headers={"Authorization": "Bearer t0ken"} if token else {})
        assert r.status_code == 405, r.text
        assert r.headers["allow"] == allow
        r = c.request(method, path)  # without the token too: nothing there to guard
        assert r.status_code == 405


def test_a_served_method_still_needs_the_token(settings, fake):
    app = create_app(settings.model_copy(update={"api_token": SecretStr("t0ken")}), Registry({"fake": fake}))
    with TestClient(app) as c:
        assert c.post("/studies", json={"scenario": "fake"}).status_code == 401
        assert c.post("/nowhere").status_code == 404
