"""Curves to large strain and curves with a peak, diagnosed at the CPU size (real engine).

- A J-shaped curve to 0.5 strain from a closed-form hyperelastic law (neo-Hookean, uniaxial
  stress: σ = (E/3)(λ⁻² − λ) in compression, λ = 1 − ε), made here: the linear baseline
  follows strain to 0.1 only, so the diagnosis must say so, fit it there, and name the
  large-deformation law (the only candidate that follows to 0.5) with a positive held-out
  gain and a modulus interval.
- Engine-made curves with the large-deformation law on (contact_law=tatara, E_c drawn at
  random): the same cause, and the modulus interval contains the truth (slow).
- A peaked curve: an unconfined bonded specimen (bond strength drawn at random) fails and
  softens; the diagnosis (between the two candidates that give an unconfined specimen a
  strength: adhesion and bonds) must name bond_strength, its interval containing the true
  strength. A peaked curve is fitted whole and checked on the held-out test (its upper
  strains are the softening after the peak, not a range to extrapolate to).

Each uses the ``cpu`` preset (8 mm × 4 mm, ~130 discs, quasi-static speed-up, the staged
search) with every candidate and three strain rates; the engine-made data are the mean of 4
packings the analysis never uses (seeds 1000+), plus 2.5 % noise per point. The draw's
seed is printed on failure; GELSWEEP_DRAW_SEED=<seed> repeats it.
"""

from __future__ import annotations

import math
import os
import secrets

import numpy as np
import pytest

from gelsweep.engine.diagnosis import run_diagnosis
from gelsweep.engine.diagnosis.analysis import FAILED_ERROR, EngineSimulator
from gelsweep.engine.diagnosis.commands import default_jobs, diagnose_options
from gelsweep.engine.diagnosis.measured import MeasuredSet, MeasuredTest
from gelsweep.engine.diagnosis.presets import get_preset
from gelsweep.engine.diagnosis.synthetic import synthesize

RATES = (1e-3, 3e-3, 1e-2)
DATA_SEEDS = (1000, 1001, 1002, 1003)
NOISE = 0.025
BUDGET = {"measured_packings": float(len(DATA_SEEDS))}


def _draw_seed() -> int:
    return int(os.environ.get("GELSWEEP_DRAW_SEED") or secrets.randbelow(2**31))


def _diagnose(ms: MeasuredSet, world: dict, candidates=None) -> dict:
    opts = diagnose_options("cpu", "compression", world, {}, candidates, dict(BUDGET), (), 0)
    return run_diagnosis(ms, opts, simulate=EngineSimulator("compression", "cpu", default_jobs()))


def _synthesize(world: dict, truth: dict, max_strain: float, points: int) -> MeasuredSet:
    pre = get_preset("cpu")
    return synthesize(
        dict(pre.fixed, **world),
        truth,
        [{"id": f"rate{r:g}", "strain_rate": r} for r in RATES],
        max_strain=max_strain,
        points=points,
        seeds=DATA_SEEDS,
        noise=NOISE,
        simulate=EngineSimulator("compression", "cpu", default_jobs()),
        common_packings=True,
    )


def _summary(r: dict) -> list:
    return [
        (c["name"], c.get("parameters"), c.get("intervals"), round(c["heldout_error"], 4), c.get("heldout_gain"))
        for c in r["candidates"]
    ]


def neo_hookean_stress(strain: np.ndarray, modulus: float) -> np.ndarray:
    """Uniaxial compression of an incompressible neo-Hookean solid: engineering stress magnitude [Pa].

    σ = (E/3)(λ⁻² − λ), λ = 1 − ε: tangent E at ε = 0, stiffening (J-shaped) beyond.
    """
    lam = 1.0 - strain
    return modulus / 3.0 * (lam**-2 - lam)


def test_a_neo_hookean_j_curve_to_half_strain_is_named_large_deformation():
    seed = _draw_seed()
    rng = np.random.default_rng(seed)
    E = float(rng.uniform(600.0, 1200.0))  # gives 0.7-1.4 kPa at 0.5: stresses the preset's E_c box can make
    strain = np.linspace(0.02, 0.5, 25)
    tests = [
        MeasuredTest(
            f"rate{r:g}",
            strain,
            neo_hookean_stress(strain, E) * (1 + NOISE * rng.standard_normal(len(strain))),
            None,
            {"strain_rate": r},
        )
        for r in RATES
    ]
    r = _diagnose(MeasuredSet(tests, "neo-Hookean"), {})
    ctx = f"draw seed {seed} (GELSWEEP_DRAW_SEED={seed}): E = {E:.4g} Pa; {_summary(r)}; limits {r.get('limits')}"
    # no linear model follows past 0.2 (every linear specimen measured had failed by then): the
    # baseline is simulated and fitted to 0.1, charged as failed past it, and said so
    base = r["baseline"]
    assert base["fitted_to_strain"] == pytest.approx(0.1) and base["heldout_error"] == FAILED_ERROR, ctx
    assert base["simulated_to_strain"] == pytest.approx(0.1), ctx
    # its own error up to there is reported (few, small stresses near the seating: not a bar)
    assert math.isfinite(base["heldout_error_within_fit"]), ctx
    assert any(p["name"] == "beyond_the_baseline_range" and p["detected"] for p in r["patterns"]), ctx
    assert any(n["kind"] == "strain" and "to 0.1 only" in n["message"] for n in r["limits"]), ctx
    # the stiffening law is named, and it follows the whole curve
    assert r["cause"] == "large_deformation", ctx
    assert r["heldout_gain"] > 0 and r["extended_error"] < r["baseline_error"], ctx
    # the neo-Hookean J is not the J of Tatara's confined specimen: measured held-out errors
    # 10.7 % and 12.5 % (two draws at E = 900 Pa, noise 2.5 %); the bar is twice that, still a
    # fortieth of the baseline's charged failure
    assert r["extended_error"] < 0.25, ctx
    lo, hi = r["intervals"]["modulus"]
    assert lo < r["parameters"]["modulus"] < hi, ctx
    # candidates of the linear law cannot follow 0.5: not simulated, charged as failed
    skipped = [c for c in r["candidates"] if c.get("simulated") is False]
    assert {c["name"] for c in skipped} >= {"power_law_stiffness", "viscoelastic_contact", "bond_strength"}, ctx


@pytest.mark.slow  # about 12 minutes on 2 cores (synthesis of 4 tatara packings to 0.5, then the diagnosis)
def test_engine_made_curves_with_tatara_contacts_are_named_with_the_true_modulus():
    seed = _draw_seed()
    E = float(np.random.default_rng(seed).uniform(3e3, 8e3))
    ms = _synthesize({}, {"modulus": E, "contact_law": "tatara"}, 0.5, 25)
    r = _diagnose(ms, {})
    ctx = f"draw seed {seed} (GELSWEEP_DRAW_SEED={seed}): tatara E_c = {E:.4g} Pa; {_summary(r)}"
    assert r["cause"] == "large_deformation", ctx
    assert r["heldout_gain"] > 0 and r["extended_error"] < r["baseline_error"], ctx
    lo, hi = r["intervals"]["modulus"]
    assert lo <= E <= hi and 0.5 * (hi - lo) <= 0.3 * E, ctx


@pytest.mark.slow  # about 7 minutes on 2 cores; passed at its first draw (docs/diagnosis.md)
def test_a_peaked_curve_of_a_bonded_specimen_is_named_bond_strength_with_its_strength():
    seed = _draw_seed()
    S = float(np.random.default_rng(seed).uniform(60.0, 100.0))
    world = {"mode": "unconfined"}
    E = 5e3
    ms = _synthesize(world, {"modulus": E, "bond_modulus": E, "bond_tensile_strength": S}, 0.07, 28)
    # the two mechanisms that give an unconfined specimen a strength of its own: contact
    # adhesion (reversible: no softening) and bonds that break (every candidate: ~30 minutes)
    r = _diagnose(ms, world, ("cohesion", "bond_strength"))
    ctx = f"draw seed {seed} (GELSWEEP_DRAW_SEED={seed}): bond strength {S:.4g} Pa; {_summary(r)}"
    assert r["cause"] == "bond_strength", ctx
    assert r["heldout_gain"] > 0 and r["extended_error"] < r["baseline_error"], ctx
    lo, hi = r["intervals"]["bond_tensile_strength"]
    assert lo <= S <= hi and 0.5 * (hi - lo) <= 0.3 * S, ctx
    # the bonds are as stiff as the contacts at the fitted modulus
    assert r["parameters"]["bond_modulus"] == pytest.approx(r["parameters"]["modulus"]), ctx
