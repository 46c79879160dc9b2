"""The command line's plots label their axes with symbols and units, as the service's pages do."""

from __future__ import annotations

import matplotlib
import pytest

from gelsweep.engine import scenarios
from gelsweep.engine.plots import axis_label, plot_results
from gelsweep.engine.scenarios.base import CaseResult

matplotlib.use("Agg")
SC = scenarios.get("compression")


def _result(cid, cor, loading="compression", failed=False):
    p = SC.validate({"cor": cor, "loading": loading})
    series = {"stress_strain": {"strain": [0.0, 0.05, 0.1], "stress_Pa": [0.0, 100.0 * cor, 200.0 * cor]}}
    metrics = {"modulus_Pa": 2000.0 * cor, "peak_stress_Pa": 200.0 * cor}
    return CaseResult(cid, p, 0, "failed" if failed else "done", "blew up" if failed else None, metrics, series)


@pytest.fixture
def labels(monkeypatch):
    """Each saved figure's file name → its axes' (x label, y label, largest y tick)."""
    from matplotlib.figure import Figure

    seen = {}
    save = Figure.savefig

    def record(fig, path, *a, **kw):
        fig.canvas.draw()
        seen[str(path).rsplit("/", 1)[-1]] = [(ax.get_xlabel(), ax.get_ylabel(), max(ax.get_ylim())) for ax in fig.axes]
        return save(fig, path, *a, **kw)

    monkeypatch.setattr(Figure, "savefig", record)
    return seen


def test_cli_plots_use_symbols_with_units(tmp_path, labels):
    results = [_result("0", 0.2), _result("1", 0.6), _result("2", 1.0, failed=True)]
    plot_results(SC, results, tmp_path, ["cor"])
    ((x, y, top),) = labels["curves.png"]
    assert (x, y) == ("ε [-]", "σ [kPa]") and top < 1  # 200 Pa drawn as 0.2 kPa
    (x, y, top), (_, y2, _) = labels["modulus_Pa_vs_cor.png"]
    assert (x, y, y2) == ("e [-]", "E [kPa]", "σ_peak [kPa]") and top < 2


def test_cli_shear_plots_are_gamma_tau(tmp_path, labels):
    plot_results(SC, [_result("0", 0.5, "shear"), _result("1", 0.9, "shear")], tmp_path, ["cor"])
    assert labels["curves.png"][0][:2] == ("γ [-]", "τ [kPa]")
    assert labels["modulus_Pa_vs_cor.png"][0][1] == "G [kPa]"


@pytest.mark.parametrize(
    "name,unit,label",
    [
        ("stress_Pa", "Pa", "σ [kPa]"),
        ("strain", "-", "ε [-]"),
        ("platen_speed", "m/s", "v_platen [m/s]"),
        ("piston_force_N", "N", "F_piston [N]"),
        ("flow_rate_kg_per_s", "kg/s", "flow_rate [kg/s]"),
        ("strain_rate_per_s", "1/s", "strain_rate [1/s]"),
        ("column_aspect_ratio", "-", "column_aspect_ratio [-]"),
    ],
)
def test_axis_label(name, unit, label):
    assert axis_label(name, unit) == label
