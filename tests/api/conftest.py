import pytest
from fake_scenario import FakeScenario
from fastapi.testclient import TestClient

from gelsweep.api.main import create_app
from gelsweep.api.registry import Registry
from gelsweep.api.settings import Settings
from gelsweep.api.worker import Worker


@pytest.fixture
def fake():
    return FakeScenario()


@pytest.fixture
def settings(tmp_path):
    return Settings(
        database_url=f"sqlite:///{tmp_path / 'test.db'}",
        max_cases=100,
        lease_s=5,
        heartbeat_s=0.05,
        poll_s=0.05,
        worker=False,
        worker_id="test-worker",
        engine_process=False,
    )


@pytest.fixture
def app(settings, fake):
    return create_app(settings, Registry({"fake": fake}))


@pytest.fixture
def client(app):
    with TestClient(app) as c:
        yield c


@pytest.fixture
def worker(app, client, settings, fake):
    """A worker on the app's store, driven by hand with run_once()."""
    return Worker(app.state.db, settings, Registry({"fake": fake}))
