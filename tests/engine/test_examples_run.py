"""Every example in examples/ runs, at a tiny size (tests/api/test_example_specs.py checks
that each spec validates and expands as the service does; this runs them).

A study spec runs its first and last cases (both ends of its sweep, one packing each)
through the engine, with only its size shrunk: the box or syringe scaled to the grains, a
short test. examples/grain_size: its script makes its three curves in a small box, and
(marked slow) the diagnosis its README gives runs on its measured.csv with the least budget. Smoke runs: what they check is that each
case ends with its metrics (or fails for the reason its example says it may), not the physics.
"""

from __future__ import annotations

import math
import os
import runpy
import subprocess
import sys
from pathlib import Path

import pytest

from gelsweep.engine import scenarios
from gelsweep.engine.scenarios import Case
from gelsweep.engine.spec import expand, load_spec_file

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
SPECS = sorted(EXAMPLES.glob("*.yaml"))


def _tiny_compression(p: dict) -> dict:
    # ~60 discs: a box of 20 × 15 radii at the 0.35 target porosity; 1 % strain at 1 mm/s
    r = p["radius"]
    return {"width": 20 * r, "height": 15 * r, "max_strain": 0.01, "platen_speed": 1e-3}


def _tiny_extrusion(p: dict) -> dict:
    # the syringe of tests/engine/test_extrusion.py (~210 discs) scaled to the swept needle:
    # grains a tenth of its diameter, the barrel three diameters wide, a shorter faster stroke
    s = p["nozzle_diameter"] / 1e-4
    return {
        "radius": 1e-5 * s,
        "barrel_width": 3e-4 * s,
        "fill_height": 2e-4 * s + p["needle_length"],
        "standoff": 1e-4 * s,
        "substrate_width": 6e-4 * s,
        "piston_speed": 1e-2 * s,
        "piston_travel": 1e-4 * s,
        "sample_interval": 2e-4,
        "steady_fraction": 0.4,
    }


def _tiny_repose(p: dict) -> dict:
    # the example's column (92 grains), released for 2 ms instead of its 0.6 s
    return {"max_time": 2e-3}


TINY = {"compression": _tiny_compression, "extrusion": _tiny_extrusion, "repose": _tiny_repose}
# cases an example says fail: particle_size's seed law at Table 1's modulus cannot carry
# the weight of millimetre grains (SPEC erratum 11)
MAY_FAIL = {("particle_size", "last"): "runaway overlap"}


def test_every_example_has_a_smoke_run():
    assert {p.stem for p in SPECS} == {
        "cor_sweep",
        "extrusion_grid",
        "friction_sweep",
        "particle_size",
        "stiffness_ratio_sweep",
        "vdw_z0",
    }, "a new example needs its tiny size here"
    assert {p.name for p in EXAMPLES.iterdir() if p.is_dir()} == {"grain_size"}
    assert all(p.suffix == ".yaml" or p.is_dir() for p in EXAMPLES.iterdir())


@pytest.mark.parametrize("path", SPECS, ids=lambda p: p.stem)
def test_example_runs_at_a_tiny_size(path):
    spec = load_spec_file(path)
    sc = scenarios.get(spec.scenario)
    expanded = expand(spec, sc, max_cases=10_000)
    ends = {"first": expanded[0], "last": expanded[-1]}
    cases = []
    for k, (end, c) in enumerate(ends.items()):
        params = sc.validate({**c.params, **TINY[spec.scenario](c.params)})
        for axis in spec.sweep:  # the sweep's own values, unshrunk
            assert params[axis] == c.params[axis], axis
        n, _ = sc.plan(Case(end, params, 0))
        assert 2 <= n <= 400, (end, n)
        cases.append(Case(f"{k:04d}", params, 0))
    results = sc.run(cases, device="cpu")
    for end, r in zip(ends, results):
        reason = MAY_FAIL.get((path.stem, end))
        if r.status != "done":
            assert reason is not None and reason in (r.error or ""), (end, r.error)
            continue
        finite = [k for k, v in r.metrics.items() if isinstance(v, float) and math.isfinite(v)]
        assert len(finite) >= 3, (end, r.metrics)


@pytest.mark.slow
def test_grain_size_example_diagnoses_at_a_tiny_size(tmp_path):
    # examples/grain_size/README.md's command (its baseline, calibration and candidates) on its
    # measured.csv, in a box of 4 × 2 mm with one packing, two samples and one iteration: the
    # smallest diagnosis of it, yet its slow platen (4e-5 m/s, a condition of the measured
    # tests) to 10 % strain makes it minutes on a CPU (measured: 158 s, shared machine)
    measured = EXAMPLES / "grain_size" / "measured.csv"
    readme = (EXAMPLES / "grain_size" / "README.md").read_text()
    assert "gelsweep diagnose examples/grain_size/measured.csv" in readme
    out = tmp_path / "report"
    args = [
        *("--set", "stiffness_law=seed", "--set", "width=4e-3", "--set", "height=2e-3"),
        *("--set", "friction=0.5", "--set", "wall_friction=0.1"),
        *("--calibrate", "modulus=1e5,3e7", "--candidates", "stiffness_law"),
        *("--seeds", "1", "--samples", "2", "--iterations", "1", "--quiet", "--out", str(out)),
    ]
    r = subprocess.run(
        [sys.executable, "-m", "gelsweep.engine.cli", "diagnose", str(measured), *args],
        capture_output=True,
        text=True,
        timeout=900,
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    assert r.returncode == 0, r.stderr
    assert (out / "report.md").is_file() and (out / "diagnosis.json").is_file()


def test_grain_size_script_makes_its_measured_curves_at_a_tiny_size():
    # make_measured.py's own function, in a box of 4 × 2 mm (the least the 0.4 mm grains fit) to 2 % strain: the three tests of
    # measured.csv (ids, conditions), each a curve of finite stresses
    import numpy as np

    from gelsweep.engine.diagnosis.measured import load_measured

    script = runpy.run_path(str(EXAMPLES / "grain_size" / "make_measured.py"))
    tiny = script["make"](fixed={**script["FIXED"], "width": 4e-3, "height": 2e-3}, max_strain=0.02)
    shipped = load_measured(EXAMPLES / "grain_size" / "measured.csv")
    assert [t.id for t in tiny.tests] == [t.id for t in shipped.tests] == ["r0.1mm", "r0.2mm", "r0.4mm"]
    for t, s in zip(tiny.tests, shipped.tests):
        assert t.conditions == s.conditions
        assert len(t.stress) > 3 and np.all(np.isfinite(t.stress)), t
