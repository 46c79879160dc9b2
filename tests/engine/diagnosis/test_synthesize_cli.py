"""`gelsweep synthesize` writes engine-made curves that `gelsweep diagnose --preset` reads back unchanged (real engine, CPU)."""

from __future__ import annotations

import json

from click.testing import CliRunner

from gelsweep.engine.cli import main
from gelsweep.engine.diagnosis.measured import load_measured

# the smallest specimen that runs (~60 discs), a coarse step: the plumbing, not the physics
TINY = ["--set", "width=4e-3", "--set", "height=3e-3", "--set", "timestep_factor=0.6"]


def test_synthesize_then_diagnose_with_the_preset(tmp_path):
    csv = tmp_path / "made.csv"
    r = CliRunner().invoke(
        main,
        [
            "synthesize",
            str(csv),
            "--preset",
            "cpu",
            *TINY,
            "--set",
            "relaxation_time=3",
            "--strain-rates",
            "1e-3,1e-2",
            "--seeds",
            "1000",
            "--noise",
            "0.02",
            "--max-strain",
            "0.03",
            "--points",
            "6",
            "--jobs",
            "1",
        ],
    )
    assert r.exit_code == 0, r.output
    text = csv.read_text()
    assert text.startswith("# gelsweep synthesize --preset cpu:") and "relaxation_time=3.0" in text
    header = next(line for line in text.splitlines() if not line.startswith("#"))
    assert header == "test_id,path,strain [-],stress [Pa],strain_rate [1/s],width [m],height [m]"
    ms = load_measured(csv)
    assert [t.id for t in ms.tests] == ["rate0.001", "rate0.01"]
    assert all(len(t.strain) == 6 and t.conditions["width"] == 4e-3 for t in ms.tests)

    out = tmp_path / "report"
    args = ["diagnose", str(csv), "--preset", "cpu", *TINY, "--seeds", "1", "--candidates", "viscoelastic_contact"]
    r = CliRunner().invoke(main, [*args, "--jobs", "1", "--quiet", "--out", str(out)])
    assert r.exit_code == 0, r.output
    d = json.loads((out / "diagnosis.json").read_text())
    assert d["options"]["strategy"] == "staged" and d["options"]["seeds"] == 1  # the preset, then the option given
    lo, hi = d["intervals"]["modulus"] if d["cause"] is None else d["intervals"]["relaxation_time"]
    assert lo < hi
    assert "(90 % " in r.output  # the summary line carries the interval
    partial = json.loads((out / "partial.json").read_text())
    assert partial["stage"] == "verification" and partial["simulations"] <= d["simulations"]
    assert "90 % interval" in (out / "report.md").read_text()


def test_unknown_preset_is_refused_naming_it(tmp_path):
    r = CliRunner().invoke(main, ["synthesize", str(tmp_path / "x.csv"), "--preset", "laptop"])
    assert r.exit_code == 2 and "preset" in r.output and "cpu" in r.output
