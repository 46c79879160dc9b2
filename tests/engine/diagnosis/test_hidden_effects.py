"""Hidden effects in engine-made "measured" data: the diagnosis must find each one (slow: run on a GPU).

For every candidate mechanism: three tests made by the engine with the mechanism on, on
packings the analysis never uses (seeds 1000+), plus 3 % noise per point: compression at
strain rates 1e-3, 3e-3 and 1e-2 /s, or, for platen friction and rolling resistance, which
compression hardly shows, shear between the platens at seating stresses 30, 60 and 90 Pa.
The analysis is given the baseline (modulus free in 1-30 kPa) and all candidates; it must
name the hidden one, recover its parameter within 25 % and gain on held-out data (the
middle test and the top quarter of the others' strain range).
Data from the baseline itself must select nothing.

    GELSWEEP_TEST_DEVICES=cuda python -m pytest -m slow tests/engine/diagnosis/test_hidden_effects.py

One diagnosis is three batches of ~420 worlds (~4e5 discs): hours on a CPU core. The
measurements behind each choice below, and every run of these tests, are in
docs/validation.md ("Hidden-effect tests"); the CPU-sized tests that run
in the default suite are test_cpu_diagnosis.py.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from gelsweep.engine.diagnosis import DiagnosisOptions, run_diagnosis
from gelsweep.engine.diagnosis.synthetic import synthesize
from gelsweep.engine.jsonsafe import plain

pytestmark = pytest.mark.slow

# the thesis's 20 mm × 10 mm specimen (~1020 discs), two packings per curve: smaller specimens'
# packing noise exceeds these effects. Frictional, so that rolling and platen friction act.
HEIGHT = 10e-3
# every test runs at the quasi-static speed-up (inertial number 1e-3, relaxation times scaled
# alike); cut flat by two diameters after genesis (trim), which halves the packing spread
FIXED = {"width": 20e-3, "height": HEIGHT, "friction": 0.5, "wall_friction": 0.1, "trim": 0.8e-3}
TRUE_MODULUS = 5e3
# strain rates 1e-3, 3e-3, 1e-2 /s: with τ = 3 s the Maxwell arm's plateau (ε̇τ = 0.003-0.03)
# lies below the strain reached, which identifies τ; the slow test pins E_c
TESTS = [
    {"id": "slow", "platen_speed": 1e-3 * HEIGHT},
    {"id": "mid", "platen_speed": 3e-3 * HEIGHT},
    {"id": "fast", "platen_speed": 1e-2 * HEIGHT},
]
OPTIONS = dict(calibrate={"modulus": (1e3, 3e4)}, seeds=2, samples=10, iterations=3)
# to 0.05: the largest overlap stays at 0.3-0.38 r (the linear law's limit is 0.5 r)
MAX_STRAIN = 0.05


def _keep(name, r):
    """Write the whole diagnosis to $GELSWEEP_DIAGNOSIS_DUMP/<name>.json when set, to study a run afterwards."""
    folder = os.environ.get("GELSWEEP_DIAGNOSIS_DUMP")
    if folder:
        Path(folder).mkdir(parents=True, exist_ok=True)
        (Path(folder) / f"{name}.json").write_text(
            json.dumps(plain({k: v for k, v in r.items() if k != "curves"}), indent=1)
        )


def _summary(r):
    return [
        (
            c["name"],
            {k: round(v, 4) for k, v in c["parameters"].items() if isinstance(v, float)},
            round(c["heldout_gain"], 3),
            round(c["delta_bic"], 1),
        )
        for c in r["candidates"]
    ]


# Each mechanism is hidden in the test where it acts: the power law and the Maxwell arm in
# confined compression; adhesion unconfined (a confined boundary stress hardly feels it);
# rolling resistance and platen friction in shear between rough platens at three seating
# stresses (rolling scales with the normal stress, adhesion adds a constant; the 60 Pa test is
# held out). Tolerance 25 %: the spread of the nearest value across picks of 2 + 2 packings.
UNCONFINED = {"mode": "unconfined"}
ROUGH_SHEAR = {"loading": "shear", "platen_friction": 0.8}
NORMAL_STRESS_TESTS = [
    {"id": f"n{s:.0f}Pa", "seating_stress": s, "platen_speed": 1e-2 * HEIGHT} for s in (30.0, 60.0, 90.0)
]
# platen friction hardly moves a compression curve (0.2-0.9 %); it carries the load when the
# platen shears the specimen, at the same three seating stresses
PLATENS_SHEAR = {"loading": "shear"}


@pytest.mark.parametrize(
    "candidate,param,value,mode,tests,holdout",
    [
        ("power_law_stiffness", "stiffness_exponent", 1.5, {}, TESTS, ()),
        ("viscoelastic_contact", "relaxation_time", 3.0, {}, TESTS, ()),
        ("rolling_resistance", "rolling_friction", 0.3, ROUGH_SHEAR, NORMAL_STRESS_TESTS, ("n60Pa",)),
        ("cohesion", "adhesion", 200.0, UNCONFINED, TESTS, ()),
        ("platen_friction", "platen_friction", 0.4, PLATENS_SHEAR, NORMAL_STRESS_TESTS, ("n60Pa",)),
    ],
    ids=["power_law", "viscoelastic", "rolling", "cohesion", "platen"],
)
def test_engine_hidden_effect_is_found(device, candidate, param, value, mode, tests, holdout):
    fixed = dict(FIXED, **mode)
    ms = synthesize(
        fixed,
        {"modulus": TRUE_MODULUS, param: value},
        tests,
        max_strain=MAX_STRAIN,
        seeds=(1000, 1001),
        noise=0.03,
        device=device,
    )
    r = run_diagnosis(ms, DiagnosisOptions(fixed=fixed, holdout=holdout, **OPTIONS), device=device)
    _keep(candidate, r)
    print(candidate, r["cause"], r["baseline_error"], r["extended_error"], _summary(r))
    assert r["cause"] == candidate, _summary(r)
    assert r["parameters"][param] == pytest.approx(value, rel=0.25)
    assert r["heldout_gain"] > 0


def test_engine_baseline_data_select_nothing(device):
    ms = synthesize(
        FIXED, {"modulus": TRUE_MODULUS}, TESTS, max_strain=MAX_STRAIN, seeds=(1000, 1001), noise=0.03, device=device
    )
    r = run_diagnosis(ms, DiagnosisOptions(fixed=FIXED, **OPTIONS), device=device)
    _keep("baseline", r)
    print("null", r["cause"], r["baseline"]["parameters"], _summary(r))
    assert r["cause"] is None, _summary(r)
    assert r["baseline"]["parameters"]["modulus"] == pytest.approx(TRUE_MODULUS, rel=0.25)


def test_engine_grain_size_names_the_stiffness_law(device):
    # SPEC erratum 10: "measured" moduli that do not depend on grain size (deformability law,
    # radii 0.1/0.2/0.4 mm), a baseline with the seed law (k_n = 2E_c(R_a+R_b), modulus ∝ R):
    # the diagnosis must name the stiffness law
    tests = [{"id": f"r{r * 1e3:.1f}mm", "radius": r, "platen_speed": 1e-2 * HEIGHT} for r in (0.1e-3, 0.2e-3, 0.4e-3)]
    fixed = dict(FIXED, stiffness_law="seed")
    ms = synthesize(
        dict(FIXED), {"modulus": TRUE_MODULUS}, tests, max_strain=MAX_STRAIN, seeds=(1000,), noise=0.03, device=device
    )
    # the seed law matches k_n = E_c t at E_c t / (4R): 12.5, 6.25 and 3.1 MPa for the three
    # radii; the common packings are made at the range's geometric middle (5.5 MPa), stiff
    # enough for a 0.1 mm specimen to carry its weight
    opts = DiagnosisOptions(
        fixed=fixed,
        calibrate={"modulus": (1e6, 3e7)},
        candidates=("stiffness_law", "power_law_stiffness", "platen_friction"),
        seeds=OPTIONS["seeds"],
        samples=OPTIONS["samples"],
        iterations=3,
    )
    r = run_diagnosis(ms, opts, device=device)
    _keep("grain_size", r)
    print("grain size", r["cause"], _summary(r))
    assert r["cause"] == "stiffness_law", _summary(r)
