"""bench/identifiability.py: the linearised per-packing estimate, and one tiny run end to end."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def _module():
    spec = importlib.util.spec_from_file_location("identifiability", ROOT / "bench" / "identifiability.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_a_packing_that_responds_as_if_its_parameter_were_shifted_is_estimated_shifted_back():
    # packing k's curves are the mean response at a + δ_k (linear in the parameter with slope
    # S_ti), so against the mean over packings it is off by (δ̄ − δ_k): the estimate is exact
    rng = np.random.default_rng(3)
    a, b = 0.2, 0.25
    slope = rng.uniform(50.0, 200.0, (3, 1, 20))  # (tests, 1, points) [Pa per unit]
    level = rng.uniform(20.0, 100.0, (3, 1, 20))
    delta = np.array([0.03, -0.01, 0.02, -0.04])
    y_a = level + delta[None, :, None] * slope
    y_b = y_a + (b - a) * slope
    est = _module().estimates(y_a, y_b, a, b)
    np.testing.assert_allclose(est, a + delta.mean() - delta, rtol=0, atol=1e-12)


def test_a_tiny_design_runs_and_writes_its_json(tmp_path):
    out = tmp_path / "id.json"
    r = _module().main(
        [
            "--scenario=periodic",
            "--set=particles=32",
            "--set=loading=biaxial",
            "--param=rolling_friction",
            "--values=0.1,0.3",
            "--vary=confining_stress=40",
            "--max-strain=0.01",
            "--points=5",
            "--seeds=3",
            "--jobs=1",
            f"--out={out}",
        ]
    )
    saved = json.loads(out.read_text())
    assert saved["simulations"] == 6 and len(saved["estimates"]) == 3
    assert np.isfinite(saved["estimate_std"]) and saved["estimate_std"] == r["estimate_std"]
    assert all(s > 0 for s in saved["sensitivity_per_unit_per_test"])
