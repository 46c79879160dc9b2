"""Extrusion report: spread over seeds, the seed's percentage tables, files written."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from gelsweep.engine import scenarios
from gelsweep.engine.geometry import REGIONS
from gelsweep.engine.scenarios import CaseResult
from gelsweep.engine.scenarios.extrusion_report import SEED_TABLE, group_results, percentage_rows, write_report

SC = scenarios.get("extrusion")
SWEPT = ["nozzle_diameter", "needle_length"]


def fake_results():
    """2 diameters × 2 lengths × 2 seeds; forces chosen so the tables are known by hand.

    entry = 0.01·k_d·(1 ± 0.1) for seeds 0/1 with k_d = 1 (200 µm), 2 (300 µm), and the
    longer needle's entry twice the shorter's; center = entry/2, exit = entry/4, substrate = entry/8.
    """
    out = []
    k = 0
    for d, kd in ((200e-6, 1.0), (300e-6, 2.0)):
        for L, kl in ((0.25e-3, 1.0), (0.5e-3, 2.0)):
            p = SC.validate({"nozzle_diameter": d, "needle_length": L})
            for seed, jit in ((0, 0.9), (1, 1.1)):
                e = 0.01 * kd * kl * jit
                m = {f"{r}_force_N": e / 2**j for j, r in enumerate(REGIONS)}
                m.update({f"{r}_mu_c": 0.1 * j for j, r in enumerate(REGIONS)})
                m.update({"piston_force_mean_N": 0.05, "field_nx": 2, "field_ny": 3})
                field = {
                    "x_m": [0, 1, 0, 1, 0, 1],
                    "y_m": [0, 0, 1, 1, 2, 2],
                    "mean_force_N": [1e-3] * 6,
                    "contacts_per_sample": [1.0] * 6,
                }
                series = {
                    "extrusion": {"time_s": [0.0, 0.1], "piston_force_N": [0.0, 0.05], "extruded_mass_kg": [0.0, 1e-6]},
                    "force_field": field,
                    "force_profile": {"y_m": [0.0, 1e-4, 2e-4], "mean_force_N": [1e-3, 2e-3, 1e-3]},
                }
                out.append(CaseResult(f"{k:04d}", p, seed, "done", None, m, series))
                k += 1
    out.append(CaseResult("fail", out[0].params, 9, "failed", "blow-up"))
    return out


def test_groups_have_mean_and_sample_std_over_seeds():
    groups = group_results(fake_results(), SWEPT)
    assert len(groups) == 4  # the failed case is left out
    mean, std, n = groups[0]["stats"]["entry_force_N"]
    # seeds 0.009 and 0.011: mean 0.01, sample std |0.011-0.009|/sqrt(2)
    assert (mean, n) == (pytest.approx(0.01), 2)
    assert std == pytest.approx(0.002 / math.sqrt(2))


def test_percentages_are_against_the_shortest_needle_entry_of_each_diameter():
    rows = percentage_rows(group_results(fake_results(), SWEPT))
    by = {(round(r["nozzle_diameter_um"]), r["needle_length_mm"]): r for r in rows}
    # 100·(F - F_ref)/F_ref: center = entry/2 → -50 %, exit → -75 %, substrate → -87.5 %;
    # the longer needle's entry is twice the reference → +100 %, whatever the diameter
    for d in (200, 300):
        assert by[(d, 0.25)]["entry_pct"] == pytest.approx(0.0)
        assert by[(d, 0.25)]["center_pct"] == pytest.approx(-50.0)
        assert by[(d, 0.25)]["substrate_pct"] == pytest.approx(-87.5)
        assert by[(d, 0.5)]["entry_pct"] == pytest.approx(100.0)
        assert by[(d, 0.5)]["exit_pct"] == pytest.approx(-50.0)
    # the seed's own Table 8 row (300 µm, 0.25 mm): 0, -81.1, -65.1, -84.1 %
    ref = SEED_TABLE[(300, 0.25)]
    assert [round(100 * (v - ref[0]) / ref[0], 1) for v in ref] == [0.0, -81.1, -65.1, -84.1]


def test_report_writes_tables_comparison_and_figures(tmp_path):
    written = write_report(SC, fake_results(), tmp_path, SWEPT)
    names = {p.name for p in written}
    for f in (
        "force_table.csv",
        "force_table.md",
        "seed_comparison.md",
        "summary.png",
        "extrusion_time.png",
        "contour_d200um_L0p25mm.png",
        "force_position_d300um_L0p5mm.png",
    ):
        assert f in names and (tmp_path / f).stat().st_size > 0, f
    rows = list(csv.DictReader((tmp_path / "force_table.csv").open()))
    assert len(rows) == 4 and float(rows[0]["entry_N"]) == pytest.approx(0.01)
    cmp = (tmp_path / "seed_comparison.md").read_text()
    assert "0.01344" in cmp and "| 300 | 0.5 | substrate | 0.00539 |" in cmp
    md = (tmp_path / "force_table.md").read_text()
    assert "± " in md and "resolved" in md


def test_report_on_a_real_tiny_run(tmp_path):
    # the writer must take the scenario's own outputs (one seed: no spread, still a table)
    from test_extrusion import tiny_case

    res = SC.run([tiny_case(piston_travel=0.03e-3, fill_height=0.15e-3)])
    assert res[0].status == "done", res[0].error
    written = write_report(SC, res, tmp_path, SWEPT)
    assert (tmp_path / "force_table.md").exists() and any(p.name.startswith("contour_") for p in written)
    f = np.array(res[0].series["force_field"]["mean_force_N"], float)
    assert np.isfinite(f).any()


def test_seed_comparison_names_the_runs_own_radius_law_and_cohesion(tmp_path):
    # the page said "r = 10 µm" whatever radius the run used: it prints the runs' own values
    res = [
        CaseResult(
            r.id,
            {**r.params, "radius": 25e-6, "stiffness_law": "seed", "vdw": True},
            r.seed,
            r.status,
            r.error,
            r.metrics,
            r.series,
        )
        for r in fake_results()
    ]
    write_report(SC, res, tmp_path, SWEPT)
    cmp = (tmp_path / "seed_comparison.md").read_text()
    assert "seed stiffness law, r = 25 µm, cohesion: vdw + adhesion 150 Pa" in cmp
    assert "r = 10 µm" not in cmp.split("(the seed:")[0]
    write_report(SC, fake_results(), tmp_path, SWEPT)
    # the scenario's default ink is adhesive
    assert (
        "deformability stiffness law, r = 10 µm, cohesion: adhesion 150 Pa"
        in (tmp_path / "seed_comparison.md").read_text()
    )
    dry = [
        CaseResult(r.id, {**r.params, "adhesion": 0.0}, r.seed, r.status, r.error, r.metrics, r.series)
        for r in fake_results()
    ]
    write_report(SC, dry, tmp_path, SWEPT)
    assert "cohesion: none" in (tmp_path / "seed_comparison.md").read_text()


def test_seed_comparison_lists_the_cases_whose_ink_did_not_extrude(tmp_path):
    res = fake_results()
    res[1].metrics.update(
        {
            "ink_regime": "drains_at_rest",
            "ink_message": "the ink drains at rest: 12 % left the needle",
            "ink_holds_at_rest": False,
            "extruded_fraction_at_rest": 0.12,
            "dripped_fraction_at_rest": 0.12,
        }
    )
    res[0].metrics.update(
        {
            "ink_regime": "extrudes",
            "ink_holds_at_rest": True,
            "extruded_fraction_at_rest": 0.0,
            "dripped_fraction_at_rest": 0.0,
        }
    )
    write_report(SC, res, tmp_path, SWEPT)
    cmp = (tmp_path / "seed_comparison.md").read_text()
    assert "Cases not extruding normally" in cmp
    assert f"{res[1].id} (d200um_L0p25mm, seed 1): the ink drains at rest: 12 % left the needle" in cmp
    # the first group: one seed of two held at rest, 6 ± 8.5 % extruded and dripped at rest
    row = next(line for line in cmp.splitlines() if line.startswith("| d200um_L0p25mm | 6"))
    assert row.count("6 ± 8.5") == 2
    assert "| 1 of 2 |" in row
