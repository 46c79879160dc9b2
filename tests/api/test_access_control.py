"""GELSWEEP_API_TOKEN: writes need the bearer token (reads too when closed); bodies and studies are bounded."""

import pytest
from fake_scenario import FakeScenario
from fastapi.testclient import TestClient

from gelsweep.api.client import Client, ServiceError
from gelsweep.api.main import create_app
from gelsweep.api.registry import Registry

SPEC = {"scenario": "fake", "sweep": {"cor": [0.2, 0.4]}}
TOKEN = "s3cret-token"


def make_client(settings, **over):
    app = create_app(settings.model_copy(update=over), Registry({"fake": FakeScenario()}))
    return TestClient(app)


@pytest.fixture
def locked(settings):
    from pydantic import SecretStr

    with make_client(settings, api_token=SecretStr(TOKEN)) as c:
        yield c


def auth(token=TOKEN):
    return {"Authorization": f"Bearer {token}"}


def test_writes_without_or_with_a_wrong_token_are_401(locked):
    for headers, why in (
        ({}, "need an API token"),
        (auth("wrong"), "invalid API token"),
        ({"Authorization": TOKEN}, "must be 'Bearer <token>'"),
        (auth(""), "must be 'Bearer <token>'"),
    ):
        r = locked.post("/studies", json=SPEC, headers=headers)
        assert r.status_code == 401 and why in r.json()["detail"], (headers, r.text)
        assert r.headers["www-authenticate"].startswith("Bearer")
    assert locked.get("/studies").json()["count"] == 0  # nothing stored
    for path in ("/studies/nope/cancel", "/ui/demo", "/ui/studies/nope/cancel"):
        assert locked.post(path).status_code == 401


def test_writes_with_the_token_are_accepted_and_reads_stay_open(locked):
    r = locked.post("/studies", json=SPEC, headers=auth())
    assert r.status_code == 202, r.text
    sid = r.json()["id"]
    assert locked.post(f"/studies/{sid}/cancel").status_code == 401
    assert locked.post(f"/studies/{sid}/cancel", headers=auth()).json()["cancelled"] == 2
    for path in (
        "/studies",
        f"/studies/{sid}",
        f"/studies/{sid}/results",
        "/scenarios",
        "/health",
        "/",
        "/openapi.json",
    ):
        assert locked.get(path).status_code == 200, path
    schema = locked.get("/openapi.json").json()
    assert schema["components"]["securitySchemes"]["bearer"]["scheme"] == "bearer"
    assert schema["paths"]["/studies"]["post"]["security"] == [{"bearer": []}]
    assert "security" not in schema["paths"]["/studies"]["get"]


def test_closed_reads_need_the_token_but_health_stays_open(settings):
    from pydantic import SecretStr

    with make_client(settings, api_token=SecretStr(TOKEN), read_requires_token=True) as c:
        assert c.get("/studies").status_code == 401 and c.get("/").status_code == 401
        assert c.get("/studies", headers=auth("nope")).status_code == 401
        assert c.get("/studies", headers=auth()).status_code == 200
        assert c.get("/health").status_code == 200


def test_no_token_configured_means_open_writes_and_the_demo_button_works(client, settings):
    assert client.post("/studies", json=SPEC).status_code == 202
    assert "security" not in client.get("/openapi.json").json()["paths"]["/studies"]["post"]
    with TestClient(create_app(settings)) as real:  # the engine's scenarios: the demo is a compression study
        r = real.post("/ui/demo", follow_redirects=False)  # the front page's one-click demo
        assert r.status_code == 303 and r.headers["location"].startswith("/ui/studies/"), r.headers["location"]
        assert real.get(r.headers["location"]).status_code == 200


def test_an_empty_token_setting_is_no_token(settings):
    from pydantic import SecretStr

    with make_client(settings, api_token=SecretStr("")) as c:
        assert c.post("/studies", json=SPEC).status_code == 202


def test_python_client_sends_the_token_from_the_environment(locked, monkeypatch):
    def client(**kw):
        c = Client("http://testserver", **kw)
        c.http = TestClient(locked.app, headers=dict(c.http.headers))  # same headers, in-process transport
        return c

    monkeypatch.delenv("GELSWEEP_API_TOKEN", raising=False)
    with pytest.raises(ServiceError, match="HTTP 401: writes need an API token"):
        client().submit(SPEC)
    assert client(token=TOKEN).submit(SPEC).startswith("s")
    monkeypatch.setenv("GELSWEEP_API_TOKEN", TOKEN)
    c = client()
    sid = c.submit(SPEC)
    assert c.cancel(sid)["cancelled"] == 2
    monkeypatch.setenv("GELSWEEP_API_TOKEN", "wrong")
    with pytest.raises(ServiceError, match="invalid API token"):
        client().cancel(sid)


def test_cli_takes_the_token_from_the_option_or_the_environment(locked, monkeypatch, tmp_path):
    from click.testing import CliRunner

    import gelsweep.api.cli as cli

    real = cli.Client

    def in_process(url, token=None):
        c = real(url, token=token)
        c.http = TestClient(locked.app, headers=dict(c.http.headers))
        return c

    monkeypatch.setattr(cli, "Client", in_process)
    monkeypatch.delenv("GELSWEEP_API_TOKEN", raising=False)
    spec = tmp_path / "s.yaml"
    spec.write_text("scenario: fake\nsweep: {cor: [0.5]}\n")
    runner = CliRunner()
    r = runner.invoke(cli.main, ["submit", str(spec)])
    assert r.exit_code != 0 and "401" in r.output
    r = runner.invoke(cli.main, ["submit", str(spec), "--token", TOKEN])
    assert r.exit_code == 0 and r.output.strip().startswith("s"), r.output
    r = runner.invoke(cli.main, ["submit", str(spec)], env={"GELSWEEP_API_TOKEN": TOKEN})
    assert r.exit_code == 0, r.output


def test_a_body_over_the_limit_is_413_before_the_route_sees_it(settings):
    with make_client(settings, max_body_bytes=2000) as c:
        big = {"scenario": "fake", "name": "x", "tags": ["t" * 60] * 40}
        r = c.post("/studies", json=big)
        assert r.status_code == 413 and "GELSWEEP_MAX_BODY_BYTES" in r.json()["detail"]

        def chunks():  # no Content-Length: counted while read
            for _ in range(10):
                yield b" " * 500

        r = c.post("/studies", content=chunks(), headers={"content-type": "application/json"})
        assert r.status_code == 413
        assert c.post("/studies", json=SPEC).status_code == 202  # a normal body still goes through
        assert c.get("/studies").json()["count"] == 1


def test_case_counts_are_bounded_without_listing_huge_ranges(client):
    import time

    t0 = time.perf_counter()
    r = client.post("/studies", json={"scenario": "fake", "sweep": {"cor": {"start": 0, "stop": 1, "num": 10**12}}})
    assert r.status_code == 422 and "the limit is 100" in r.text
    assert time.perf_counter() - t0 < 2
    r = client.post("/studies", json={"scenario": "fake", "sweep": {"cor": {"start": 10**400, "stop": 1, "num": 2}}})
    assert r.status_code == 422 and "finite number" in r.text
    r = client.post("/studies", json={"scenario": "fake", "sweep": {"cor": [0.5]}, "seeds": 1001})
    assert r.status_code == 422


def test_wait_for_db_returns_when_the_store_answers_and_fails_after_its_timeout(tmp_path):
    import time

    from click.testing import CliRunner

    import gelsweep.api.cli as cli

    runner = CliRunner()
    ok = runner.invoke(cli.main, ["wait-for-db", "--database-url", f"sqlite:///{tmp_path / 'x.db'}"])
    assert ok.exit_code == 0 and "is up" in ok.output, ok.output
    t0 = time.monotonic()  # a directory that does not exist: never reachable
    bad = runner.invoke(
        cli.main, ["wait-for-db", "--timeout", "1", "--database-url", f"sqlite:///{tmp_path / 'no' / 'x.db'}"]
    )
    assert bad.exit_code == 1 and "not reachable after 1 s" in bad.output and time.monotonic() - t0 < 5
