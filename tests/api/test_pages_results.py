"""What the pages say about a study's results: failures and their reasons, units, plot axes."""

import re

from fake_scenario import FakeScenario

from gelsweep.api.registry import Registry
from gelsweep.api.worker import Worker
from gelsweep.engine.scenarios.base import CaseResult


class FailsInGenesis(FakeScenario):
    """Every case fails before it has a curve, as a compression case that cannot carry its weight."""

    def run(self, cases, device="cpu", progress=None):
        return [
            CaseResult(
                c.id, c.params, c.seed, "failed", f"runaway overlap (fake, cor {c.params['cor']:g})", {"steps": 10}
            )
            for c in cases
        ]


class Rates(FakeScenario):
    """Done cases that report a strain rate [1/s] and a platen speed [m/s], as compression does."""

    def run(self, cases, device="cpu", progress=None):
        out = super().run(cases, device, progress)
        for r in out:
            r.metrics.update({"strain_rate_per_s": 0.25, "platen_speed_used_m_per_s": 1e-3})
        return out


def _run(app, settings, scenario):
    Worker(app.state.db, settings, Registry({"fake": scenario})).run_once()


def _comments(svg: str) -> list[str]:
    """The texts of a matplotlib SVG (each glyph run follows a comment with its text)."""
    return re.findall(r"<!-- (.*?) -->", svg)


def test_a_study_whose_every_case_failed_says_so_and_why(client, app, settings):
    sid = client.post("/studies", json={"scenario": "fake", "sweep": {"cor": [0.2, 0.4]}}).json()["id"]
    _run(app, settings, FailsInGenesis())
    html = client.get(f"/ui/studies/{sid}").text
    assert 'class="bar failed"' in html  # not the green bar of a study that worked
    failures = html.split('id="failures"')[1].split("</section>")[0]
    assert "Every case failed" in failures
    assert "runaway overlap (fake, cor 0.2)" in failures and "runaway overlap (fake, cor 0.4)" in failures
    texts = " ".join(_comments(client.get(f"/ui/studies/{sid}/curves.svg").text))
    assert "no curves yet" not in texts and "2 of 2 cases failed" in texts
    assert "2 of 2 cases failed" in " ".join(_comments(client.get(f"/ui/studies/{sid}/metrics.svg").text))


def test_a_partly_failed_study_counts_its_failures(client, app, settings):
    sid = client.post("/studies", json={"scenario": "fake", "sweep": {"cor": [0.2, 0.4, 0.6]}}).json()["id"]
    _run(app, settings, FakeScenario(fail_cor=0.4))
    failures = client.get(f"/ui/studies/{sid}").text.split('id="failures"')[1].split("</section>")[0]
    assert "1 of 3 cases failed" in failures and "blew up (fake)" in failures and f"{sid}-0001" in failures


def test_a_running_study_has_no_curves_yet_and_a_done_one_lists_no_failures(client, worker):
    sid = client.post("/studies", json={"scenario": "fake", "sweep": {"cor": [0.2]}}).json()["id"]
    assert "no curves yet" in _comments(client.get(f"/ui/studies/{sid}/curves.svg").text)
    worker.run_once()
    html = client.get(f"/ui/studies/{sid}").text
    assert 'id="failures"' not in html and 'class="bar done"' in html


def test_case_page_gives_rates_their_units(client, app, settings):
    sid = client.post("/studies", json={"scenario": "fake", "sweep": {"cor": [0.2]}}).json()["id"]
    _run(app, settings, Rates())
    html = client.get(f"/ui/cases/{sid}-0000").text
    units = dict(re.findall(r"<tr><td>(\w+)</td><td>[^<]*</td><td>([^<]*)</td></tr>", html))
    assert units["strain_rate_per_s"] == "1/s" and units["platen_speed_used_m_per_s"] == "m/s"
    assert units["modulus_Pa"] == "Pa" and units["wall_time_s"] == "s"


def test_plot_axes_are_symbols_with_units(client, worker):
    sid = client.post("/studies", json={"scenario": "fake", "sweep": {"cor": [0.2, 0.6]}}).json()["id"]
    worker.run_once()
    curves = _comments(client.get(f"/ui/studies/{sid}/curves.svg").text)
    assert "ε [-]" in curves and "σ [kPa]" in curves and "stress_Pa" not in curves
    # the cor = 0.6 curve reaches 12 Pa: drawn in kPa, the y ticks stop near 0.012
    assert max(float(t) for t in curves if re.fullmatch(r"[0-9.]+", t)) < 0.1
    metrics = _comments(client.get(f"/ui/studies/{sid}/metrics.svg").text)
    assert "E [kPa]" in metrics and "σ_peak [kPa]" in metrics and "e [-]" in metrics
    assert "modulus_Pa" in metrics  # the panel's title names the table's column
    case = _comments(client.get(f"/ui/cases/{sid}-0000/stress_strain.svg").text)
    assert "ε [-]" in case and "σ [kPa]" in case


def test_shear_curves_are_gamma_and_tau():
    from gelsweep.api import plots

    svg = plots.curves_svg(
        [("a", {"strain": [0, 0.1], "stress_Pa": [0, 50]})], "strain", "stress_Pa", "-", "Pa", "t", loading="shear"
    ).decode()
    assert "γ [-]" in _comments(svg) and "τ [kPa]" in _comments(svg)
