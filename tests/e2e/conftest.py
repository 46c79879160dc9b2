"""End-to-end fixtures: the real engine, a real server, studies that finished on it."""

import pytest
from e2e_support import COLLISION_SWEEP, TINY_COMPRESSION, Server

from gelsweep.api.client import Client


@pytest.fixture(scope="session")
def engine_runs():
    """The real engine must run a collision (fails, not skips: e2e tests need the engine)."""
    from gelsweep.engine import scenarios

    sc = scenarios.get("collision")
    (r,) = sc.run([scenarios.Case("probe", sc.validate({}), 0)])
    assert r.status == "done", r.error
    return True


@pytest.fixture(scope="session")
def server(engine_runs, tmp_path_factory):
    d = tmp_path_factory.mktemp("e2e")
    s = Server(d / "gelsweep.db", d / "server.log").start()
    yield s
    s.stop()


@pytest.fixture(scope="session")
def api(server):
    with Client(server.url) as c:
        yield c


@pytest.fixture(scope="session")
def collision_study(api):
    sid = api.submit(COLLISION_SWEEP)
    assert api.wait(sid, progress=False, poll_s=0.2, timeout_s=120)["status"] == "done"
    return sid


@pytest.fixture(scope="session")
def compression_study(api):
    sid = api.submit(TINY_COMPRESSION)
    assert api.wait(sid, progress=False, poll_s=0.2, timeout_s=120)["status"] == "done"
    return sid
