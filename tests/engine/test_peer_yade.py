"""gelsweep against YADE and LAMMPS on the same packing and compression test (bench/peers.py at a small size)."""

from __future__ import annotations

import importlib.util
import json
import shutil
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def run_peers(tmp_path, code: str) -> tuple[dict, object]:
    sys.path.insert(0, str(ROOT / "bench"))
    import peers

    out = tmp_path / "peers.json"
    peers.main(["--particles", "600", "--codes", f"gelsweep,{code}", "--json", str(out), "--keep", str(tmp_path)])
    return json.loads(out.read_text()), peers


def check_agreement(res: dict, peers, code: str) -> None:
    # Same packing, contact law (k_n = 2E R_aR_b/(R_a+R_b), k_s = k_n/2, μ 0.5, smooth walls),
    # local damping on the whole force, time step, platen speed and seating stress in both
    # codes: the curves must agree within the 10 % in the modulus (least squares over
    # 0-0.1) and in the stress at 0.02, 0.05, 0.08 and 0.1 strain (each the mean over ±0.005).
    # The codes integrate in different precisions (float32, float64) and a granular packing
    # amplifies round-off into different rearrangements, so the curves differ by those, not
    # by a constant; at 600 spheres that was 0-8 % (largest at 0.02, where the stress is
    # only a few seating stresses).
    c = res["comparisons"][code]
    diffs = {k: v for k, v in c.items() if k.endswith("rel_diff")}
    assert len(diffs) == 1 + len(peers.STRAINS)
    assert all(abs(v) <= peers.TOLERANCE for v in diffs.values()), diffs
    # both ran the same specimen: the platen seated at the same height (one step's travel
    # and the seating stress's noise apart)
    g, p = res["runs"]["gelsweep"], res["runs"][code]
    assert p["height_m"] == pytest.approx(g["height_m"], rel=2e-3)
    assert g["particle_steps_per_s"] > 0 and p["particle_steps_per_s"] > 0


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("yade") is None and shutil.which("yadedaily") is None, reason="YADE is not installed (Debian package yade)")
def test_stress_strain_agrees_with_yade(tmp_path):
    res, peers = run_peers(tmp_path, "yade")
    check_agreement(res, peers, "yade")


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("lammps") is None, reason="LAMMPS is not installed (PyPI lammps and mpich)")
def test_stress_strain_agrees_with_lammps(tmp_path):
    res, peers = run_peers(tmp_path, "lammps")
    check_agreement(res, peers, "lammps")
