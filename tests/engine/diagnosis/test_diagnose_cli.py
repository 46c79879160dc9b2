"""`gelsweep diagnose` end to end on the real engine, at the smallest size that runs (CPU)."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from gelsweep.engine.cli import main

# two lab-style tests: strain in %, stress in kPa, platen speed in mm/min (60 discs, 5 % strain);
# at a coarse step (0.6 of the critical one; near-frictionless discs barely load the shear
# mode): this tests the command's plumbing, not the physics
MEASURED = "test_id,strain [%],stress [kPa],platen_speed [mm/min]\n" + "".join(
    f"{t},{e:.2f},{0.004 * e * (1 + 0.1 * k):.5f},{v}\n"
    for k, (t, v) in enumerate((("A", 0.06), ("B", 0.6)))
    for e in (0.5, 1, 1.5, 2, 2.5, 3, 3.5, 4, 4.5, 5)
)
TINY = [
    "--set",
    "width=4e-3",
    "--set",
    "height=3e-3",
    "--set",
    "timestep_factor=0.6",
    "--calibrate",
    "modulus=2e3,2e4",
    "--candidates",
    "power_law_stiffness",
    "--seeds",
    "1",
    "--samples",
    "2",
    "--iterations",
    "1",
    "--quiet",
]


def test_diagnose_writes_the_report(tmp_path):
    src = tmp_path / "measured.csv"
    src.write_text(MEASURED)
    out = tmp_path / "report"
    r = CliRunner().invoke(main, ["diagnose", str(src), *TINY, "--out", str(out)])
    assert r.exit_code == 0, r.output
    d = json.loads((out / "diagnosis.json").read_text())
    assert {"cause", "parameters", "baseline_error", "extended_error", "heldout_gain", "candidates", "patterns"} <= set(
        d
    )
    assert [c["name"] for c in d["candidates"]] == ["power_law_stiffness"]
    # calibration: models × samples × tests × seeds; verification: each model's best (unless it
    # is the baseline's own) × tests × 2 fresh packings
    verified = 1 + sum(not c["best_is_baseline"] for c in d["candidates"])
    assert d["simulations"] == (1 + 1) * 2 * 2 * 1 + verified * 2 * 2
    assert d["verification_seeds"] == [1, 2]  # after the calibration's seed 0
    # 0.06 mm/min = 1e-6 m/s: the lab units reached the simulation in SI
    speeds = {t["id"]: t["conditions"]["platen_speed"] for t in d["tests"]}
    assert speeds["A"] == pytest.approx(1e-6) and speeds["B"] == pytest.approx(1e-5)
    for name in ("report.md", "curves.csv", "curves.png"):
        assert (out / name).is_file()


def test_diagnose_rejects_a_bad_file_naming_the_column(tmp_path):
    src = tmp_path / "bad.csv"
    src.write_text("strain [-],stress [furlongs]\n0.01,1\n0.02,2\n0.03,3\n")
    r = CliRunner().invoke(main, ["diagnose", str(src), "--out", str(tmp_path / "r")])
    assert r.exit_code == 2
    assert "stress" in r.output and "furlongs" in r.output


def test_diagnose_rejects_an_unknown_candidate(tmp_path):
    src = tmp_path / "m.csv"
    src.write_text(MEASURED)
    r = CliRunner().invoke(main, ["diagnose", str(src), "--candidates", "telepathy", "--out", str(tmp_path / "r")])
    assert r.exit_code == 2 and "candidates" in r.output


def test_diagnose_jobs_gives_the_same_diagnosis(tmp_path):
    # each batch split over two processes: by batch invariance the same curves, so the same
    # calibration, choice and errors, down to the last bit (only the wall time differs)
    src = tmp_path / "measured.csv"
    src.write_text(MEASURED)
    runs = []
    for jobs in ("1", "2"):
        r = CliRunner().invoke(main, ["diagnose", str(src), *TINY, "--jobs", jobs, "--out", str(tmp_path / jobs)])
        assert r.exit_code == 0, r.output
        d = json.loads((tmp_path / jobs / "diagnosis.json").read_text())
        d.pop("wall_time_s")
        runs.append(d)
    assert runs[0] == runs[1]
