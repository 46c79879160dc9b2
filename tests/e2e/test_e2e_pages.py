"""The pages in headless Chromium: a finished study's plots and table, the comparison page's seed
bands, the API docs with no network beyond the server, a cancelled study.

Needs Debian's `chromium`; skipped only outside CI (CI=true makes a missing browser an error).
"""

import os
import re
import shutil
import subprocess
from pathlib import Path

import httpx
import pytest
from e2e_support import TINY_COMPRESSION, Server

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
if CHROMIUM is None and not os.environ.get("CI"):
    pytest.skip("chromium is not installed (apt-get install chromium)", allow_module_level=True)

FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
    "--hide-scrollbars",
]


def chromium(tmp_path, *args: str) -> subprocess.CompletedProcess:
    assert CHROMIUM, "chromium is required in CI: apt-get install chromium"
    profile = tmp_path / "profile"
    profile.mkdir(exist_ok=True)
    return subprocess.run(
        [CHROMIUM, *FLAGS, f"--user-data-dir={profile}", *args], capture_output=True, text=True, timeout=90
    )


def test_study_page_renders_plots_and_table(server, compression_study, tmp_path):
    url = f"{server.url}/ui/studies/{compression_study}"
    dom = chromium(tmp_path, "--virtual-time-budget=5000", "--dump-dom", url)
    assert dom.returncode == 0, dom.stderr[-2000:]
    html = dom.stdout
    tag = re.search(r'<img[^>]*id="curves"[^>]*>', html)  # onload stamps data-loaded with the decoded width
    assert tag, "no curves image"
    width = re.search(r'data-loaded="(\d+)"', tag.group(0))
    assert width and int(width.group(1)) > 100, f"curves image did not load: {tag.group(0)}"
    # plotly.js (from /static/vendor/plotly) drew one plot per metric, each with its seed band
    metrics = re.search(r'<div[^>]*id="metrics"[^>]*>', html)
    assert metrics and 'data-loaded="2"' in metrics.group(0), metrics and metrics.group(0)
    assert html.count('class="main-svg"') >= 2
    table = html.split('id="results"', 1)[1].split("</table>", 1)[0]
    assert len(re.findall(r"<tr>", table)) == 1 + 2  # header + two cases
    assert "modulus_Pa" in table and "cor [-]" in table and 'class="status done"' in table

    shot = tmp_path / "study.png"
    r = chromium(tmp_path, "--window-size=1280,1500", f"--screenshot={shot}", url)
    assert r.returncode == 0 and shot.stat().st_size > 20_000
    keep = os.environ.get("GELSWEEP_SCREENSHOT")
    if keep:
        shutil.copy(shot, keep)


def test_front_page_shows_the_demo_button_and_the_study(server, compression_study, tmp_path):
    dom = chromium(tmp_path, "--dump-dom", server.url + "/")
    assert dom.returncode == 0
    assert 'id="start-demo"' in dom.stdout and compression_study in dom.stdout


# every host but the server's is unresolvable: a page that needs the internet cannot load it
OFFLINE = "--host-resolver-rules=MAP * ~NOTFOUND , EXCLUDE 127.0.0.1"
ASSET = re.compile(r'(?:src|href)\s*=\s*["\']([^"\']+)["\']|url\(\s*["\']?(https?:[^)"\']+)')


def external_assets(html: str) -> list[str]:
    """src/href values (and CSS url()s) that leave the server: absolute or protocol-relative URLs."""
    found = [a or b for a, b in ASSET.findall(html)]
    return [u for u in found if re.match(r"(https?:)?//", u)]


@pytest.fixture(scope="module")
def seeded_study(api):
    """Two seeds per cor value: the seed spread is a band of non-zero width."""
    spec = {**TINY_COMPRESSION, "name": "e2e seeded compression", "seeds": 2}
    sid = api.submit(spec)
    assert api.wait(sid, progress=False, poll_s=0.2, timeout_s=180)["status"] == "done"
    return sid


def band_paths(html: str) -> list[str]:
    """The d attributes of plotly's filled areas (fill: tonexty traces are drawn as path.js-fill)."""
    return re.findall(r'<path[^>]*class="js-fill"[^>]*d="([^"]+)"', html) + re.findall(
        r'<path[^>]*d="([^"]+)"[^>]*class="js-fill"', html
    )


def test_comparison_page_draws_seed_bands(server, compression_study, seeded_study, tmp_path):
    url = f"{server.url}/ui/compare?study={seeded_study}&study={compression_study}&metric=modulus_Pa&param=cor"
    raw = httpx.get(url).text
    assert not external_assets(raw), external_assets(raw)
    assert '<script src="/static/vendor/plotly/plotly.min.js">' in raw
    dom = chromium(tmp_path, OFFLINE, "--virtual-time-budget=15000", "--dump-dom", url)
    assert dom.returncode == 0, dom.stderr[-2000:]
    html = dom.stdout
    plot = re.search(r'<div[^>]*id="compare-plot"[^>]*>', html)
    assert plot and 'data-loaded="2"' in plot.group(0), plot and plot.group(0)
    bands = band_paths(html)
    assert len(bands) >= 2, "no band per study"
    # the seeded study's band encloses an area: its path has both edges (two x values each, closed)
    assert any(d.count("L") >= 3 and d.endswith("Z") for d in bands), bands
    table = html.split('id="compare-cases"', 1)[1].split("</table>", 1)[0]
    assert table.count("<tr") == 1 + 4 + 2  # header, four seeded cases, two of the other study
    assert "modulus_Pa [Pa]" in table and 'class="sortable"' in html

    page = chromium(
        tmp_path, OFFLINE, "--virtual-time-budget=15000", "--dump-dom", f"{server.url}/ui/studies/{seeded_study}"
    )
    metrics = re.search(r'<div[^>]*id="metrics"[^>]*>', page.stdout)
    assert metrics and 'data-loaded="2"' in metrics.group(0) and len(band_paths(page.stdout)) >= 2


@pytest.mark.parametrize("path, rendered", [("/docs", 'class="opblock'), ("/redoc", "api-content")])
def test_api_docs_render_without_internet(server, tmp_path, path, rendered):
    raw = httpx.get(server.url + path).text
    assert not external_assets(raw), external_assets(raw)
    for asset in re.findall(r'(?:src|href)="(/static/[^"]+)"', raw):
        assert httpx.get(server.url + asset).status_code == 200, asset
    dom = chromium(tmp_path, OFFLINE, "--virtual-time-budget=15000", "--dump-dom", server.url + path)
    assert dom.returncode == 0, dom.stderr[-2000:]
    # the operations are there only if the JavaScript loaded and read /openapi.json
    assert rendered in dom.stdout and "/studies/{study_id}/rerun" in dom.stdout, dom.stdout[-3000:]


def test_a_cancelled_study_shows_as_cancelled(tmp_path):
    quiet = Server(tmp_path / "quiet.db", tmp_path / "quiet.log", worker=False).start()  # nothing runs its cases
    try:
        sid = httpx.post(quiet.url + "/studies", json={**TINY_COMPRESSION, "seeds": 2}).json()["id"]
        r = httpx.post(f"{quiet.url}/studies/{sid}/cancel").json()
        assert (r["status"], r["cancelled"]) == ("cancelled", 4)
        dom = chromium(tmp_path, "--virtual-time-budget=3000", "--dump-dom", f"{quiet.url}/ui/studies/{sid}")
        assert dom.returncode == 0, dom.stderr[-2000:]
        assert re.search(r'class="status cancelled" id="study-status">cancelled<', dom.stdout)
        assert 'id="cancelled-note"' in dom.stdout and 'id="cancel"' not in dom.stdout  # no cancel button left
        assert "4 cancelled" in dom.stdout
    finally:
        quiet.stop()


def test_a_running_study_page_is_updated_by_server_sent_events(tmp_path):
    """The page is served once; a case finishing after it opened its event stream shows up in place."""
    import sys
    import threading
    import time

    import uvicorn

    sys.path.insert(0, str(Path(__file__).parents[1] / "api"))
    from e2e_support import free_port
    from fake_scenario import FakeScenario

    from gelsweep.api.main import create_app
    from gelsweep.api.registry import Registry
    from gelsweep.api.settings import Settings
    from gelsweep.api.worker import Worker

    settings = Settings(
        database_url=f"sqlite:///{tmp_path / 'live.db'}",
        worker=False,
        engine_process=False,
        worker_id="live",
        events_poll_s=0.1,
        batch_size=1,
        events_max_s=1.0,
    )  # a stream open at the end would hold headless Chromium's virtual time
    registry = Registry({"fake": FakeScenario()})
    app = create_app(settings, registry)
    served, connected = [], threading.Event()

    async def watched(scope, receive, send):  # notes page loads and the stream's opening
        if scope["type"] == "http":
            served.append(scope["path"])
            if scope["path"].endswith("/events"):
                connected.set()
        await app(scope, receive, send)

    port = free_port()
    server = uvicorn.Server(uvicorn.Config(watched, host="127.0.0.1", port=port, log_level="error"))
    threading.Thread(target=server.run, daemon=True).start()
    while not server.started:
        time.sleep(0.05)
    try:
        url = f"http://127.0.0.1:{port}"
        sid = httpx.post(url + "/studies", json={"scenario": "fake", "sweep": {"cor": [0.2, 0.6, 1.0]}}).json()["id"]

        def one_case_once_connected():
            assert connected.wait(60)
            assert Worker(app.state.db, settings, registry).run_once()  # one case (batch_size 1) finishes

        t = threading.Thread(target=one_case_once_connected)
        t.start()
        dom = chromium(tmp_path, "--virtual-time-budget=8000", "--dump-dom", f"{url}/ui/studies/{sid}")
        t.join(10)
        assert dom.returncode == 0, dom.stderr[-2000:]
        assert re.search(r'id="counts">1 done, 2 queued<|id="counts">2 queued, 1 done<', dom.stdout), re.findall(
            r'id="counts">[^<]*<', dom.stdout
        )
        assert re.search(r'id="study-status">running<', dom.stdout)
        assert served.count(f"/ui/studies/{sid}") == 1  # updated in place, not reloaded
    finally:
        server.should_exit = True
