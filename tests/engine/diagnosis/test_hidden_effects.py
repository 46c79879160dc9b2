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
    (one diagnosis is three batches of ~420 worlds; run groups of tests in parallel with -k)
    (on a CPU core, the platen and rolling tests each ran for more than 2 h 30 min without
    finishing: a batch of ~420 worlds is ~4e5 discs, ~0.13 s a step at the CPU benchmark's
    ~3e6 particle-steps/s, and each iteration re-settles the packings before loading them)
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

# the thesis's 20 mm × 10 mm specimen (~1020 discs of r = 0.2 mm), two packings per curve:
# smaller specimens cannot carry these effects. Measured on CPU: at 4 mm × 3 mm (~60 discs)
# two packings' stresses at 2.5 % strain differ 2.7× (26 vs 10 Pa), and a diagnosis of
# baseline data put E_c at 1.15 kPa for 5 kPa; at 8 mm × 4 mm (~160 discs) the packing
# spread is 11 % of the stress and hidden rolling resistance (μ_r = 0.3) is absorbed by the
# modulus (baseline held-out error 7 %, no candidate beats the noise). Frictional, so that
# rolling resistance and platen friction have something to act on.
HEIGHT = 10e-3
# The analysis (and so synthesize) runs every test at the quasi-static speed-up unless told
# otherwise (inertial number 1e-3, relaxation times scaled by the same factor), so every test
# costs ~7 000 load steps instead of 0.37-3.7 M at the nominal speeds. Measured on CPU at this
# size, common packings: with τ = 0 the 1e-3 and 1e-2 /s curves are then identical, and τ = 3 s
# raises the stress at strain 0.1 by ×1.36 at 1e-2 /s (×1.39 without the speed-up) and ×1.08
# at 1e-3 /s.
# Cut flat by two diameters after genesis (trim 0.8 mm, ~75 discs), so the platen meets a level
# surface: measured on CPU (fast rate, strain 0.05, 4 packings) this halves the level spread
# between packings, the noise that limits every recovery: confined 4.9 % -> 2.3 %, unconfined
# with adhesion 200 Pa 5.1 % -> 3.4 % (largest overlap 0.35-0.49 r -> 0.31-0.36 r).
FIXED = {"width": 20e-3, "height": HEIGHT, "friction": 0.5, "wall_friction": 0.1, "trim": 0.8e-3}
TRUE_MODULUS = 5e3
# strain rates 1e-3, 3e-3, 1e-2 /s; with τ = 3 s the Maxwell arm's plateau (ε̇τ = 0.003-0.03)
# sits below the strains of 0.1 and identifies τ, while the slow test pins E_c
TESTS = [
    {"id": "slow", "platen_speed": 1e-3 * HEIGHT},
    {"id": "mid", "platen_speed": 3e-3 * HEIGHT},
    {"id": "fast", "platen_speed": 1e-2 * HEIGHT},
]
OPTIONS = dict(calibrate={"modulus": (1e3, 3e4)}, seeds=2, samples=10, iterations=3)
# Since the time step resolves the frictional contacts (CPU, fast rate, packing 1000 resettled
# at E_c 5 kPa), the largest overlap, at a top disc wedged under the flat platen, is ~0.09 r at
# seating and grows about linearly with strain: confined 0.25 r at strain 0.027 and the 0.5 r
# failure limit at 0.091 (baseline); 0.47 r at 0.1 with τ = 3 s; 0.48 r at 0.1 unconfined with
# adhesion 200 Pa, rolling 0.3 and platens 0.8. At 0.1 the data themselves sit at the failure
# limit; at 0.05 the largest is ~0.3-0.38 r. The recoveries below were measured at 0.1 with the
# old step; at 0.05 with the new step only the null test has run (H200, alone, 2 min 25 s;
# again on an H100 under the packing-noise rule, 4 min 28 s beside other runs, the same
# figures to the digit): nothing selected, E_c 5.62 kPa, verified held-out error 0.134 on
# fresh packings (0.031 on the calibration's own: two packings differ by ~13 % at this
# strain); packing noise 0.013; the nearest candidate, the power law (gain 0.027, ΔBIC −0.7),
# fails the relative-gain and ΔBIC bars.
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


# Each mechanism is hidden in the test where it acts. Measured on CPU at this size (fast rate,
# common packings, E_c = 5 kPa; "shape" = what remains after the best rescaling of the
# baseline curve, which a modulus change could absorb):
# - confined: packing noise 4.5 % of the stress, shape noise 2.5 %; power law m = 1.5 changes
#   the shape by 8.9 % (to strain 0.05, released engine, packings 0 and 1: level 11 % apart,
#   shape noise 1.4-1.5 %, m = 1.5 changes the shape by 7.8-8.2 % and the stress at 0.05 ×1.4-1.5), the Maxwell arm (τ = 3 s) the level by ×1.39 at 1e-2/s (rate-dependent,
#   so not absorbable by one modulus); rolling resistance μ_r = 0.3 (shape 2.0 %, level ×0.97)
#   and adhesion 200 Pa (shape 1.9 %, level ×1.02) change less than the packing noise: a
#   confined specimen's boundary stress hardly feels them;
# - unconfined: packing noise 9.4 %, shape noise ~8.5 %; adhesion 200 Pa raises the stress
#   ×2.9 (shape 24 %), rolling resistance 0.3 ×1.32 (the strength plateau, which the modulus
#   does not set).
# - platen friction 0.8 against the walls' 0.1 (quasi-static speed-up, 2 packings): the stress
#   moves by 0-8 %, no more than the packing noise, confined, unconfined, and unconfined with
#   adhesion 200 Pa; free discs roll along a platen instead of sliding on it. (With rolling
#   resistance 0.3 as well, unconfined with adhesion 200 Pa, it raised the stress ×1.10-1.19
#   at strain 0.1 with the old time step; 0.2-0.9 % at 0.05 now, see PLATENS_SHEAR below.)
# First GPU run (H100, 2 + 2 packings, before the platen test moved): baseline data selected
# nothing (E_c 5.08 kPa); the Maxwell arm and adhesion were named with τ = 14.4 s and 98 Pa;
# the power law was not named (m = 1.19, its gain below the packing noise); rolling
# resistance was taken for cohesion. Measured on CPU after it, common packings at the
# speed-up: after each packing's best scale factor, two packings' curves still differ by
# 3.7-4 % in shape; m = 1.5 changes the shape by 9.5 %, m = 2 by 14 % but with 7.3 % between
# packings, and the run's (τ 14.4 s, E_c 4.14 kPa) differs from the truth by 7 % RMS. The
# recoveries are limited by packing noise: more packings per curve, not larger effects.
# Unconfined without cohesion the specimen slumps under its own weight (40-60 Pa): the
# baseline's error against E_c is not monotonic and changes with the packings (at 15 kPa 0.12
# on one pair, 0.33 on another), so E_c is not identifiable and the rolling test can name the
# wrong cause; rolling resistance raises the slump ×1.16-1.34 (spread 7.5-10 %) but a
# cohesive specimen (adhesion 200 Pa) by 0 to −9 %.
# So rolling resistance is hidden in a shear test under rough platens (0.8, known to the
# baseline), where the specimen shears within and rolling resistance carries load. Measured
# on CPU at this size (fast rate, trim 0.8 mm, packings 0 and 1, to shear strain 0.05), peak
# shear stress: seated at the gravity stress (33 Pa) 11.1-11.5 Pa without, 20.4-23.3 Pa
# with μ_r = 0.3 (×1.9), 13.3-14.9 with adhesion 20 Pa, 14.3-16.2 with 60 Pa; seated at
# 90 Pa 24.5-26.3 without, 41.7-45.5 with μ_r = 0.3 (×1.7), 27.8-29.3 with adhesion 20 Pa.
# Rolling resistance scales with the normal stress, adhesion adds about the same stress at
# both: three tests at seating stresses 30, 60 and 90 Pa tell them apart (60 held out).
# A scan at E_c 5 kPa of the analysis's packings (0, 1) against the "measured" ones (1000,
# 1001, μ_r 0.3; they differ by 16 %, 6 % and 3 % RMS at 30, 60, 90 Pa): relative error over
# the three tests 0.071 at μ_r 0.2 and 0.3, 0.122 at 0.4, while adhesion 20, 60 or 200 Pa
# (without rolling) stays at 0.25-0.35. Per test the nearest μ_r is 0.4, 0.2 and 0.3. Largest
# overlap 0.15-0.27 r. Rescanned (fresh geneses, same seeds; 0.2/0.3/0.4 reproduce to the digit):
# 0.25 gives 0.053 and 0.35 0.094, so the analysis's packings come nearest at ~0.25, inside the
# ±25 % by 0.025. This recovery is packing-noise limited: over 4 + 4 packings (0-3 against
# 1000-1003) one packing's curve strays 10-12 % RMS from the mean of the eight, while μ_r
# 0.225-0.375 moves the mean peak of packings 0-3 by only −8 % / +5-6 % at 60 and 90 Pa and
# ~1 % at 30 Pa (d ln τ / d ln μ_r ≈ 0.25-0.30), and across the 36 picks of 2 + 2 packings
# the nearest μ_r ranges 0.15-0.45, inside the band in 13 (4 + 4: below 0.2, packing 1003
# being low). Hiding 0.1 is no better (same sensitivity; the test's packings nearest at 0.08,
# picks 0-0.2). Within 25 % every time would take a difference of packing means well under
# 4 %, i.e. tens of packings per curve or a much larger specimen: on this draw of packings
# the scan lands inside the band, on another draw it may not.
UNCONFINED = {"mode": "unconfined"}
ROUGH_SHEAR = {"loading": "shear", "platen_friction": 0.8}
NORMAL_STRESS_TESTS = [
    {"id": f"n{s:.0f}Pa", "seating_stress": s, "platen_speed": 1e-2 * HEIGHT} for s in (30.0, 60.0, 90.0)
]
# Platen friction hardly acts in compression (measured on CPU, released engine, strain 0.05:
# trimmed, unconfined with adhesion 200 Pa and rolling 0.3, platens 0.8 against 0.1 move the
# stress by 0.2-0.9 %; untrimmed to 0.03 by 1-2 % against 2 % between packings). It carries
# the load when the platen shears the specimen (loading=shear: seated at the gravity stress,
# the top platen holds its height and moves sideways). Measured on CPU at this size (fast
# rate, speed-up, trim 0.8 mm, packings 0 and 1, to shear strain 0.05): a smooth platen (0.1)
# slides at τ = 0.1 σ_n (3.07 and 3.12 Pa); the peak shear stress is 7.5-7.6 Pa at 0.3,
# 9.4-9.7 at 0.4, 10.6-11.0 at 0.5 and 11.1-11.5 at 0.8, where the specimen shears within:
# around the hidden 0.4, ±25 % moves the peak by ±12-15 %. But between packings the shear
# curves differ more than in compression, less so under more normal stress: at E_c 5 kPa, the
# "measured" packings (1000, 1001, μ_p 0.4) differ by 33 % RMS seated at 33 Pa, 23 % at 60 Pa
# and 12 % at 90 Pa; the analysis's packings (0, 1) scanned over μ_p against them are nearest
# at 0.45-0.5 at 33 Pa (relative error 0.07-0.08, 0.09 at the truth), at the truth at 60 Pa
# (0.3: 0.17, 0.4: 0.041, 0.5: 0.049) and at 90 Pa (0.12, 0.046, 0.092). So this test, too,
# shears at seating stresses 30, 60 and 90 Pa. Largest overlap 0.11-0.27 r. Over the three
# tests (fresh geneses, same seeds) the analysis's packings come nearest at ~0.42 (relative
# error 0.188 / 0.112 / 0.060 / 0.061 / 0.069 at 0.3 / 0.35 / 0.4 / 0.45 / 0.5); across the 36
# picks of 2 + 2 of packings 0-3 and 1000-1003 the nearest lies in the ±25 % band in 31, 11 of
# them at its lower edge, 0.3 (0.25-0.49 in all): 0.3 and 0.5 move the mean peak of packings
# 0-3 by −15-26 % and +9-16 % against one packing's 15-20 % RMS from the mean of eight, more
# than rolling resistance moves it (the rolling test's scan above: 13 of its 36 picks inside).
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
    # the seed law matches the measured k_n = E_c t at E_c t / (4R): 12.5, 6.25 and 3.1 MPa for
    # the three radii. The common packings are made at the box's geometric middle, and must
    # carry their weight there: (1e5, 3e7) put it at 1.7 MPa, where the 0.1 mm grains' column
    # overlapped past the failure limit in genesis (H200); at (1e6, 3e7) it is 5.5 MPa, where
    # a 0.1 mm specimen settles (CPU: porosity 0.17, coordination 4.6)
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
