"""A store that refuses writes: every write route is a 503 with its cause and Retry-After, /health says so."""

from __future__ import annotations

from sqlalchemy import event


def read_only(app):
    """Every new connection of the app's store refuses writes, as a read-only SQLite file does
    (SQLITE_READONLY: "attempt to write a readonly database"; the tests run as root, who can
    write a file whatever its mode, so the connection is made read-only instead)."""
    engine = app.state.db.engine

    @event.listens_for(engine, "connect")
    def _ro(dbapi_conn, _record):
        dbapi_conn.execute("pragma query_only = on")

    engine.dispose()  # connections made before are closed; the next ones are read-only


def test_a_read_only_sqlite_store_is_a_503_with_its_cause_and_health_reports_it(client, app):
    assert client.get("/health").json()["store"] == {"state": "ok", "cause": None}
    sid = client.post("/studies", json={"scenario": "fake"}).json()["id"]
    read_only(app)
    r = client.post("/studies", json={"scenario": "fake"})
    assert r.status_code == 503, r.text
    assert r.json() == {"detail": "store unavailable: the store is read-only"}
    assert r.headers["retry-after"] == "5"
    assert client.post(f"/studies/{sid}/cancel").status_code == 503
    h = client.get("/health")
    assert h.status_code == 503 and h.headers["retry-after"] == "5"
    assert h.json()["status"] == "unavailable" and h.json()["store"]["state"] == "read-only"
    assert client.get(f"/studies/{sid}").status_code == 200  # reads go on


def test_a_full_disk_is_a_503_naming_it(client, app):
    # SQLITE_FULL: max_page_count caps the file at its present size, as a full disk does
    engine = app.state.db.engine

    @event.listens_for(engine, "connect")
    def _full(dbapi_conn, _record):
        pages = dbapi_conn.execute("pragma page_count").fetchone()[0]
        dbapi_conn.execute(f"pragma max_page_count = {pages}")

    engine.dispose()
    big = {"scenario": "fake", "name": "x" * 200, "sweep": {"cor": [0.1 + 0.001 * k for k in range(100)]}}
    r = client.post("/studies", json=big)
    assert r.status_code == 503, r.text
    assert r.json()["detail"] == "store unavailable: the store's disk is full" and "retry-after" in r.headers
