"""Hidden effects in engine-made data, diagnosed at the CPU size (real engine, no stand-in).

For each candidate mechanism: three tests made by the engine with the mechanism on at a
magnitude drawn at random from a stated range, each the mean of 4 packings (seeds 1000+,
which the analysis never uses) plus 2.5 % noise per point. The analysis (the preset named
in CASES, every candidate, told that the data average 4 packings) must name the
mechanism, give a 90 % interval that contains the true value with a half-width of at most
30 % of it, and gain on held-out data. Baseline data must name nothing, and the modulus
interval must contain the true modulus.

The draw's seed is printed on failure; rerun one draw with GELSWEEP_DRAW_SEED=<seed>.
GELSWEEP_DIAGNOSIS_DUMP=<folder> keeps each diagnosis as JSON (and <label>.partial.json
after every batch while it runs).

In the default suite: the power law, the Maxwell arm and the null (about 2 minutes each on
2 cores). Marked slow: rolling resistance (biaxial cells through the peak: named, but its
interval ~2.7 times the bar, and ~20 minutes), adhesion (same design: rolling resistance
named instead, ~22 minutes) and platen friction (over 15 minutes, and its walled shear test
hardly sees it: 6 % of the curve per unit of platen friction against 45 % packing noise);
docs/diagnosis.md has the measured runs and designs (bench/identifiability.py).

    python -m pytest -m slow tests/engine/diagnosis/test_cpu_diagnosis.py -k cohesion
"""

from __future__ import annotations

import json
import math
import os
import secrets
from pathlib import Path

import numpy as np
import pytest

from gelsweep.engine.diagnosis import run_diagnosis
from gelsweep.engine.diagnosis.analysis import EngineSimulator
from gelsweep.engine.diagnosis.commands import default_jobs, diagnose_options
from gelsweep.engine.diagnosis.presets import get_preset
from gelsweep.engine.diagnosis.synthetic import synthesize
from gelsweep.engine.jsonsafe import plain

TRUE_MODULUS = 5e3
RATES = [{"id": f"rate{r:g}", "strain_rate": r} for r in (1e-3, 3e-3, 1e-2)]
SEATS = [{"id": f"seat{s:g}", "seating_stress": s, "strain_rate": 1e-2} for s in (20.0, 40.0, 60.0)]
# past the peak (strain 0.1): the strength there pins rolling resistance 3.4 times better than
# the rise to 0.05 (bench/identifiability.py: per-packing scatter 0.028 against 0.097 at μ_r 0.2)
CELL_SEATS = [{"id": f"cell{s:g}", "seating_stress": s, "strain_rate": 1e-2} for s in (10.0, 20.0, 40.0)]
DATA_SEEDS = (1000, 1001, 1002, 1003)
NOISE = 0.025
# The data average 4 packings, which the intervals are told; the search is the preset's.
BUDGET = {"measured_packings": float(len(DATA_SEEDS))}

# mechanism → (parameter, range the truth is drawn from, preset, world where it acts, tests,
# strain the data run to: the preset's unless given).
# The periodic cell (cpu-cell, common cell packings) carries what acts inside the material:
# the power law (shape) and the Maxwell arm (rate) in oedometric compression; rolling
# resistance and adhesion in biaxial compression, where they set the strength, at three
# confining stresses: a friction-like rolling resistance scales with the confinement, an
# adhesion stress does not, so the three tell them apart (at one confinement both fitted
# a rolling-resistance data set, adhesion the better). Adhesion is drawn at the
# confinements' scale (15-40 Pa for 10-40 Pa). The platens' friction needs platens: a
# shear test between them (cpu).
CASES = {
    "power_law_stiffness": ("stiffness_exponent", (1.5, 2.0), "cpu-cell", {}, RATES, None),
    "viscoelastic_contact": ("relaxation_time", (2.0, 5.0), "cpu-cell", {}, RATES, None),
    "rolling_resistance": ("rolling_friction", (0.2, 0.4), "cpu-cell", {"loading": "biaxial"}, CELL_SEATS, 0.1),
    "cohesion": ("adhesion", (15.0, 40.0), "cpu-cell", {"loading": "biaxial"}, CELL_SEATS, 0.1),
    "platen_friction": ("platen_friction", (0.5, 0.9), "cpu", {"loading": "shear"}, SEATS, None),
}


def _draw_seed() -> int:
    return int(os.environ.get("GELSWEEP_DRAW_SEED") or secrets.randbelow(2**31))


def _diagnose(
    preset: str, world: dict, truth: dict, tests: list[dict], label: str, max_strain: float | None = None
) -> dict:
    pre = get_preset(preset)
    scenario = pre.options.get("scenario", "compression")
    fixed = dict(pre.fixed, **world)
    syn = pre.synthesize
    jobs = default_jobs()
    ms = synthesize(
        fixed,
        {"modulus": TRUE_MODULUS, **truth},
        tests,
        max_strain=max_strain or syn["max_strain"],
        points=syn["points"],
        seeds=DATA_SEEDS,
        noise=NOISE,
        simulate=EngineSimulator(scenario, "cpu", jobs),
        common_packings=True,
        scenario=scenario,
    )
    opts = diagnose_options(preset, scenario, world, {}, None, dict(BUDGET), (), 0)
    folder = os.environ.get("GELSWEEP_DIAGNOSIS_DUMP")

    def keep(name: str, d: dict) -> None:
        if folder:
            Path(folder).mkdir(parents=True, exist_ok=True)
            (Path(folder) / name).write_text(json.dumps(plain({k: v for k, v in d.items() if k != "curves"}), indent=1))

    r = run_diagnosis(
        ms,
        opts,
        simulate=EngineSimulator(scenario, "cpu", jobs),
        partial=lambda d: keep(f"{label}.partial.json", d),
    )
    keep(f"{label}.json", r)
    return r


def _summary(r: dict) -> list:
    return [
        (
            c["name"],
            {k: round(v, 4) for k, v in c["parameters"].items() if isinstance(v, float)},
            {k: [round(x, 4) for x in v] for k, v in c.get("intervals", {}).items()},
            round(c["heldout_gain"], 3),
            round(c["delta_bic"], 1),
        )
        for c in r["candidates"]
    ]


# not yet passing or too slow for the default suite (docs/diagnosis.md): rolling resistance
# is named, but its interval is ~2.7 times the bar (μ_r 0.2008: 0.167, 0.028-0.351; the
# modulus, free, trades off against it) after ~20 minutes; adhesion, same design, was named
# rolling resistance (σ_a 15.1: fitted 20.4 at E_c 1.8 kPa); the walled shear test of platen friction takes over 15 minutes and moves by
# 6 % per unit of it (only an unconfined cohesive specimen shows it, at ~10 s a simulation)
SLOW = ("rolling_resistance", "cohesion", "platen_friction")


@pytest.mark.parametrize("mechanism", [pytest.param(m, marks=pytest.mark.slow) if m in SLOW else m for m in CASES])
def test_hidden_mechanism_is_named_with_an_interval_around_the_truth(mechanism):
    seed = _draw_seed()
    param, (lo, hi), preset, world, tests, max_strain = CASES[mechanism]
    value = float(np.random.default_rng(seed).uniform(lo, hi))
    r = _diagnose(preset, world, {param: value}, tests, f"{mechanism}_{seed}", max_strain)
    ctx = f"draw seed {seed} (GELSWEEP_DRAW_SEED={seed}): {param} = {value:.4g}; {_summary(r)}"
    assert r["cause"] == mechanism, ctx
    ilo, ihi = r["intervals"][param]
    assert ilo <= value <= ihi, ctx
    # half-width at most 30 % of the truth: the bar for a usable recovery
    assert 0.5 * (ihi - ilo) <= 0.3 * value, ctx
    assert r["heldout_gain"] > 0 and r["extended_error"] < r["baseline_error"], ctx


def test_baseline_data_name_nothing_and_the_modulus_interval_holds_the_truth():
    seed = _draw_seed()
    r = _diagnose("cpu-cell", {}, {}, RATES, f"null_{seed}")
    ctx = f"{_summary(r)}; baseline {r['baseline']['parameters']} {r['baseline']['intervals']}"
    assert r["cause"] is None, ctx
    lo, hi = r["intervals"]["modulus"]
    assert lo <= TRUE_MODULUS <= hi, ctx
    assert math.isfinite(r["packing_spread"]), ctx
