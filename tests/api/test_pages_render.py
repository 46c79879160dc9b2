"""Pages and plots render (HTML structure, SVG content) and the demo button creates the COR sweep."""

import re

from fastapi.testclient import TestClient

from gelsweep.api.demo import DEMO_SPEC
from gelsweep.api.main import create_app
from gelsweep.api.registry import Registry


def test_front_page_lists_studies_and_offers_the_demo(client):
    sid = client.post("/studies", json={"scenario": "fake", "name": "my sweep", "sweep": {"cor": [0.2]}}).json()["id"]
    html = client.get("/").text
    assert 'action="/ui/demo"' in html and "Run COR sweep" in html
    assert f'href="/ui/studies/{sid}"' in html and "my sweep" in html


def test_study_page_has_plots_table_and_downloads(client, worker):
    sid = client.post("/studies", json={"scenario": "fake", "sweep": {"cor": [0.2, 0.6, 1.0]}}).json()["id"]
    running = client.get(f"/ui/studies/{sid}").text
    assert 'http-equiv="refresh"' not in running  # follows its progress by server-sent events instead
    assert f'data-events="/ui/studies/{sid}/events"' in running and 'src="/static/live.js"' in running
    assert f'action="/ui/studies/{sid}/cancel"' in running
    worker.run_once()
    html = client.get(f"/ui/studies/{sid}").text
    assert 'http-equiv="refresh"' not in html and "live.js" not in html
    assert f'src="/ui/studies/{sid}/curves.svg' in html and f'data-src="/ui/studies/{sid}/metrics.json"' in html
    assert f'href="/ui/studies/{sid}/metrics.svg' in html
    assert f"/studies/{sid}/results?format=csv" in html and f"/studies/{sid}/results?format=json" in html
    rows = re.findall(r"<tr>.*?</tr>", html.split('id="results"')[1], re.S)
    assert len(rows) == 1 + 3 and "cor [-]" in rows[0] and "modulus_Pa" in rows[0]
    assert "600" in rows[2]  # modulus of the cor = 0.6 case
    for plot in ("curves", "metrics"):
        r = client.get(f"/ui/studies/{sid}/{plot}.svg")
        assert r.status_code == 200 and r.headers["content-type"].startswith("image/svg+xml")
        assert r.text.lstrip().startswith("<?xml") and "<svg" in r.text
    metrics_svg = client.get(f"/ui/studies/{sid}/metrics.svg").text
    assert "modulus_Pa" in metrics_svg and "peak_stress_Pa" in metrics_svg


def test_case_page_shows_params_metrics_and_its_curve(client, worker):
    sid = client.post("/studies", json={"scenario": "fake", "sweep": {"cor": [0.2]}}).json()["id"]
    worker.run_once()
    html = client.get(f"/ui/cases/{sid}-0000").text
    assert "modulus_Pa" in html and "kg/m^3" in html and f"/ui/cases/{sid}-0000/stress_strain.svg" in html
    assert client.get(f"/ui/cases/{sid}-0000/stress_strain.svg").status_code == 200
    assert client.get(f"/ui/cases/{sid}-0000/nope.svg").status_code == 404
    assert client.get("/ui/cases/nope").status_code == 404


def test_demo_button_submits_the_cor_sweep(settings):
    from gelsweep.engine import scenarios  # the real parameter table (validation needs no Warp kernels)

    app = create_app(settings, Registry({"compression": scenarios.get("compression")}))
    with TestClient(app) as c:
        r = c.post("/ui/demo", follow_redirects=False)
        assert r.status_code == 303 and r.headers["location"].startswith("/ui/studies/s")
        sid = r.headers["location"].rsplit("/", 1)[1]
        s = c.get(f"/studies/{sid}").json()
        assert s["case_count"] == len(DEMO_SPEC["sweep"]["cor"]) * DEMO_SPEC["seeds"] == 15 and s["swept"] == ["cor"]
        cases = c.get(f"/studies/{sid}/cases").json()["data"]
        assert [(x["params"]["cor"], x["seed"]) for x in cases] == [
            (e, k) for e in (0.2, 0.4, 0.6, 0.8, 1.0) for k in range(3)
        ]
        assert "19 grains tall" in c.get("/").text


def test_cancel_button_cancels_and_returns_to_the_page(client):
    sid = client.post("/studies", json={"scenario": "fake", "sweep": {"cor": [0.2, 0.4]}}).json()["id"]
    r = client.post(f"/ui/studies/{sid}/cancel", follow_redirects=False)
    assert r.status_code == 303 and r.headers["location"] == f"/ui/studies/{sid}"
    assert client.get(f"/studies/{sid}").json()["counts"]["cancelled"] == 2
    assert 'id="cancel"' not in client.get(f"/ui/studies/{sid}").text


def test_metric_plot_draws_one_line_per_value_of_the_other_axis(client, worker):
    sid = client.post(
        "/studies", json={"scenario": "fake", "sweep": {"cor": [0.2, 0.6, 1.0], "friction": [0.1, 0.3]}}
    ).json()["id"]
    worker.run_once()
    svg = client.get(f"/ui/studies/{sid}/metrics.svg").text
    assert "friction=0.1" in svg and "friction=0.3" in svg  # the legend names both groups


def test_a_failed_case_curve_is_plotted_dashed_and_exported(client, app, settings):
    # a compression case that fails while loading keeps its curve to the failure: the study
    # page draws it (dashed, legend "(failed)") and the curves CSV carries its rows
    from fake_scenario import FakeScenario

    from gelsweep.api.worker import Worker

    w = Worker(app.state.db, settings, Registry({"fake": FakeScenario(fail_cor=0.4)}))
    sid = client.post("/studies", json={"scenario": "fake", "sweep": {"cor": [0.2, 0.4]}}).json()["id"]
    w.run_once()
    svg = client.get(f"/ui/studies/{sid}/curves.svg").text
    assert "cor=0.4" in svg and "(failed)" in svg and "cor=0.2" in svg
    assert "stroke-dasharray" in svg  # the failed curve's line style
    csv = client.get(f"/studies/{sid}/results?format=csv&table=stress_strain").text.splitlines()
    assert sum(line.startswith(f"{sid}-0001,") for line in csv) == 2, csv


def test_comparison_data_has_one_line_per_study_and_group_with_the_seed_spread(client, worker):
    a = client.post(
        "/studies", json={"scenario": "fake", "name": "A", "sweep": {"cor": [0.2, 0.6]}, "seeds": 3}
    ).json()["id"]
    b = client.post(
        "/studies", json={"scenario": "fake", "name": "B", "sweep": {"cor": [0.2], "friction": [0.1, 0.3]}}
    ).json()["id"]
    while worker.run_once():
        pass
    d = client.get("/ui/compare/data.json", params={"study": [a, b], "metric": "modulus_Pa", "param": "cor"}).json()
    assert (d["unit"], d["param"]) == ("Pa", "cor") and [s["name"] for s in d["studies"]] == ["A", "B"]
    (line,) = d["studies"][0]["lines"]
    # fake: modulus_Pa = 1000·cor·(1 + seed), seeds 0, 1, 2 → at cor 0.2: 200, 400, 600; mean 400, sample sd 200
    assert line["x"] == [0.2, 0.6] and line["n"] == [3, 3] and line["mean"][0] == 400.0 and line["sd"][0] == 200.0
    assert (line["lo"][0], line["hi"][0]) == (200.0, 600.0) and len(line["points"]) == 6
    assert [g["label"] for g in d["studies"][1]["lines"]] == ["friction=0.1", "friction=0.3"]
    assert d["studies"][1]["lines"][0]["sd"] == [0.0]  # one seed: no spread
    html = client.get("/ui/compare", params={"study": [a, b]}).text
    assert "<option selected>modulus_Pa</option>" in html and "<option selected>cor</option>" in html
    assert html.count('<tr><td><a href="/ui/studies/') == 6 + 2 and 'class="sortable"' in html
    assert 'src="/static/vendor/plotly/plotly.min.js"' in html
    assert client.get("/static/vendor/plotly/plotly.min.js").status_code == 200
    empty = client.get("/ui/compare").text
    assert "Choose studies above" in empty
