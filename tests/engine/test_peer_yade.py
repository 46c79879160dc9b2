"""gelsweep against YADE and LAMMPS on the same packing and compression test (bench/peers.py at a small size)."""

from __future__ import annotations

import importlib.util
import json
import shutil
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
HAVE = {
    "yade": shutil.which("yade") is not None or shutil.which("yadedaily") is not None,
    "lammps": importlib.util.find_spec("lammps") is not None,
}


@pytest.fixture(scope="module")
def peers_run(tmp_path_factory):
    """One run of bench/peers.py on a 600-sphere packing made by gelsweep, with every peer installed."""
    sys.path.insert(0, str(ROOT / "bench"))
    import peers

    folder = tmp_path_factory.mktemp("peers")
    codes = ",".join(["gelsweep"] + [c for c, ok in HAVE.items() if ok])
    out = folder / "peers.json"
    peers.main(
        ["--particles", "600", "--maker", "gelsweep", "--codes", codes, "--json", str(out), "--keep", str(folder)]
    )
    return json.loads(out.read_text()), peers


def check_agreement(peers_run, code: str) -> None:
    # Same packing, contact law (k_n = 2E R_aR_b/(R_a+R_b), k_s = k_n/2, μ 0.5, smooth walls),
    # local damping on the whole force, time step, platen speed and seating stress in both
    # codes: the curves must agree within the 10 % in the modulus (least squares over
    # 0-0.1) and in the stress at 0.02, 0.05, 0.08 and 0.1 strain (each the mean over ±0.005),
    # each code's strain counted from its own seating, as it runs the test. The codes
    # integrate in different precisions (float32, float64) and a granular packing amplifies
    # round-off into different rearrangements, so the curves differ by those, not by a
    # constant: 0-8 % measured at 300-1500 spheres on such a packing (at 600: YADE 2.6-5.3 %,
    # LAMMPS 3.6-7.6 %).
    res, peers = peers_run
    c = res["comparisons"][code]
    diffs = {k: v for k, v in c.items() if k.endswith("_rel_diff") and k.startswith(("modulus", "stress_at"))}
    assert len(diffs) == 1 + len(peers.STRAINS)
    assert all(abs(v) <= peers.TOLERANCE for v in diffs.values()), diffs
    # both ran the same specimen: the platen seated at the same height, to what the re-settles
    # make of the surface grains (measured 0.01-0.36 % of H0, a tenth of a grain diameter)
    assert abs(c["seated_height_rel_diff"]) < 5e-3
    g, p = res["runs"]["gelsweep"], res["runs"][code]
    assert g["particle_steps_per_s"] > 0 and p["particle_steps_per_s"] > 0


@pytest.mark.slow
@pytest.mark.skipif(not HAVE["yade"], reason="YADE is not installed (Debian package yade)")
def test_stress_strain_agrees_with_yade(peers_run):
    check_agreement(peers_run, "yade")


@pytest.mark.slow
@pytest.mark.skipif(not HAVE["lammps"], reason="LAMMPS is not installed (PyPI lammps and mpich)")
def test_stress_strain_agrees_with_lammps(peers_run):
    check_agreement(peers_run, "lammps")
