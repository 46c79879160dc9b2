"""gelsweep against YADE on the same packing and compression test (bench/peers.py at a small size)."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("yade") is None and shutil.which("yadedaily") is None, reason="YADE is not installed (Debian package yade)")
def test_stress_strain_agrees_with_yade(tmp_path):
    # Same packing, contact law (k_n = 2E R_aR_b/(R_a+R_b), k_s = k_n/2, μ 0.5, smooth walls),
    # local damping, time step, platen speed and seating stress in both codes: the curves
    # must agree within the 10 % in the modulus (least squares over 0-0.1) and in
    # the stress at 0.02, 0.05, 0.08 and 0.1 strain (each the mean over ±0.005). The two
    # integrate in different precisions (float32, float64) and a granular packing amplifies
    # round-off, so the curves differ by their packings' rearrangements, not by a constant.
    sys.path.insert(0, str(ROOT / "bench"))
    import peers

    out = tmp_path / "peers.json"
    peers.main(["--particles", "600", "--codes", "gelsweep,yade", "--json", str(out), "--keep", str(tmp_path)])
    res = json.loads(out.read_text())
    c = res["comparisons"]["yade"]
    diffs = {k: v for k, v in c.items() if k.endswith("rel_diff")}
    assert len(diffs) == 1 + len(peers.STRAINS)
    assert all(abs(v) <= peers.TOLERANCE for v in diffs.values()), diffs
    # both ran the same specimen: the platen seated at the same height
    g, y = res["runs"]["gelsweep"], res["runs"]["yade"]
    assert y["height_m"] == pytest.approx(g["height_m"], rel=2e-3)
    assert g["particle_steps_per_s"] > 0 and y["particle_steps_per_s"] > 0
