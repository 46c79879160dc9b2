"""The analysis layer (calibration, split, selection) against a closed-form stand-in for the engine.

The stand-in maps the same parameters as the engine's compression test to a stress-strain
curve in closed form, with a packing-dependent wiggle that plays the packing noise. It
tests the statistics only; tests/engine/diagnosis/test_hidden_effects.py hides the effects
in real engine data.
"""

from __future__ import annotations

import numpy as np
import pytest

from gelsweep.engine.diagnosis import DiagnosisOptions, run_diagnosis, write_report
from gelsweep.engine.diagnosis.analysis import relative_error
from gelsweep.engine.diagnosis.synthetic import synthesize
from gelsweep.engine.params import ParamError

HEIGHT = 3e-3


def toy_curve(p: dict, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """σ(ε) [Pa] of a stand-in specimen: 0.3 E ε times the mechanisms' closed forms.

    power law: (ε/0.05)^(m-1); Maxwell arm (stiffness = the spring's, relaxation time τ,
    strain rate ε̇ = v/H): + 0.3 E ε̇ τ (1 - e^(-ε/(ε̇ τ))); platen friction μ_p:
    × (1 + 4 μ_p ε); rolling μ_r: + 0.3 E μ_r 0.02 (1 - e^(-ε/0.02)); adhesion σ_a:
    - 0.2 σ_a (1 - e^(-ε/0.01)); seed stiffness law: E → E·4R/t. Packing noise: 2 % wiggle.
    """
    e = np.arange(0.0, p["max_strain"] + 1e-12, p["strain_increment"])
    E = p["modulus"] * (4 * p.get("radius", 0.2e-3) / 1.0 if p.get("stiffness_law") == "seed" else 1.0)
    m = p.get("stiffness_exponent", 1.0)
    s = 0.3 * E * e * np.power(np.maximum(e, 1e-12) / 0.05, m - 1)
    tau = p.get("relaxation_time", 0.0)
    if tau > 0:
        rate = p["platen_speed"] / HEIGHT
        s = s + 0.3 * E * rate * tau * (1 - np.exp(-e / (rate * tau)))
    mu_p = p.get("platen_friction", -1.0)
    s = s * (1 + 4 * max(mu_p, 0.0) * e)
    s = s + 0.3 * E * p.get("rolling_friction", 0.0) * 0.02 * (1 - np.exp(-e / 0.02))
    s = s - 0.2 * p.get("adhesion", 0.0) * (1 - np.exp(-e / 0.01))
    s = s * (1 + 0.02 * np.sin(60 * e + 1.7 * seed))
    return e, s


def toy_simulate(jobs, progress=None):
    return [toy_curve(p, seed) for p, seed in jobs]


# strain rates 1e-3, 3.3e-3, 1e-2 /s: with τ = 3 s the arm's plateau 0.3 E ε̇τ (ε̇τ = 0.003-0.03,
# well below the strains of 0.1) is what identifies τ; the slow test pins E
TESTS = [
    {"id": "slow", "platen_speed": 3e-6},
    {"id": "mid", "platen_speed": 1e-5},
    {"id": "fast", "platen_speed": 3e-5},
]
FIXED = {"height": HEIGHT}


def diagnose(truth: dict, **opts):
    ms = synthesize(FIXED, {"modulus": 8e3, **truth}, TESTS, seeds=(1000,), noise=0.03, simulate=toy_simulate)
    o = DiagnosisOptions(fixed=FIXED, calibrate={"modulus": (1e3, 1e5)}, seeds=2, samples=16, iterations=4, **opts)
    return run_diagnosis(ms, o, simulate=toy_simulate)


@pytest.mark.parametrize(
    "candidate,param,value",
    [
        ("power_law_stiffness", "stiffness_exponent", 1.6),
        ("viscoelastic_contact", "relaxation_time", 3.0),
    ],
)
def test_hidden_effect_is_named_and_recovered(candidate, param, value):
    # the data carry one effect the analysis is not told about (other packings, 3 % noise):
    # it must name that candidate, recover the parameter within 25 % and gain on held-out data.
    # (The stand-in's other mechanisms are there as rivals; their closed forms are not all
    # distinguishable from each other - its platen friction mimics the power law - so the
    # per-mechanism checks on engine data are in test_hidden_effects.py.)
    r = diagnose({param: value})
    assert r["cause"] == candidate, [
        (c["name"], round(c["heldout_gain"], 3), round(c["delta_bic"], 1)) for c in r["candidates"]
    ]
    assert r["parameters"][param] == pytest.approx(value, rel=0.25)
    assert r["heldout_gain"] > 0 and r["extended_error"] < r["baseline_error"]


def test_baseline_data_select_no_extension():
    r = diagnose({})
    assert r["cause"] is None, [
        (c["name"], round(c["heldout_gain"], 3), round(c["delta_bic"], 1)) for c in r["candidates"]
    ]
    assert r["baseline"]["parameters"]["modulus"] == pytest.approx(8e3, rel=0.1)


def test_nested_candidates_never_fit_worse_than_the_baseline():
    # a candidate whose added parameter has an "off" value contains the baseline: the
    # baseline's samples are its samples too, so its best training error is at most the
    # baseline's (equal when the baseline's best wins, which then reports the null value).
    # The stiffness-law and contact-law switches and the bond strength (bonds off is no
    # strength) are not nested and reuse nothing.
    r = diagnose({})
    base = r["baseline"]
    for c in r["candidates"]:
        if c["name"] in ("stiffness_law", "large_deformation", "bond_strength"):
            assert c["baseline_samples_reused"] == 0
            continue
        assert c["baseline_samples_reused"] == base["samples"], c["name"]
        assert c["calibration_train_error"] <= base["calibration_train_error"], c["name"]
        if c["best_is_baseline"]:  # verified as the baseline (the same simulations)
            assert c["train_error"] == base["train_error"] and c["heldout_error"] == base["heldout_error"]
            assert c["delta_bic"] < 0 and not c["justified"]  # same fit, one parameter more
    nulls = {
        "power_law_stiffness": ("stiffness_exponent", 1.0),
        "rolling_resistance": ("rolling_friction", 0.0),
        "cohesion": ("adhesion", 0.0),
    }
    for c in r["candidates"]:
        if c["best_is_baseline"] and c["name"] in nulls:
            name, v = nulls[c["name"]]
            assert c["parameters"][name] == v


def test_rate_dependence_is_named_as_a_pattern():
    r = diagnose({"relaxation_time": 3.0})
    pats = {p["name"]: p for p in r["patterns"]}
    assert pats["rate_dependence_between_tests"]["detected"]


def test_packing_spread_is_reported():
    # the stand-in's packings differ by a 2 % wiggle, 0.02 sin(60ε + 1.7 seed): two packings'
    # curves deviate from their mean by ~0.02·|sin(0.85)|·0.7 ≈ 1 % of the stress (RMS); the
    # measure must see it, well below the 3 % noise it must not include
    r = diagnose({}, candidates=("power_law_stiffness",))
    assert 0.002 < r["packing_spread"] < 0.03


def test_middle_rate_test_is_held_out():
    r = diagnose(
        {},
        candidates=("power_law_stiffness",),
    )
    held = {t["id"]: t["held_out_test"] for t in r["tests"]}
    assert held == {"slow": False, "mid": True, "fast": False}


def test_report_files(tmp_path):
    r = diagnose({"stiffness_exponent": 1.6}, candidates=("power_law_stiffness", "platen_friction"))
    paths = write_report(r, tmp_path)
    names = {p.name for p in paths}
    assert {"diagnosis.json", "report.md", "curves.csv", "curves.png", "candidates.png"} <= names
    import json

    d = json.loads((tmp_path / "diagnosis.json").read_text())
    assert {"cause", "parameters", "baseline_error", "extended_error", "heldout_gain", "candidates"} <= set(d)
    assert (tmp_path / "curves.csv").read_text().splitlines()[
        0
    ] == "test_id,strain,measured_Pa,baseline_Pa,extended_Pa,held_out"
    assert "power_law_stiffness" in (tmp_path / "report.md").read_text()


def test_relative_error_definition():
    # RMS(sim - meas)/RMS(meas): meas = [1, 1], sim = [1.1, 0.9] → 0.1
    m = np.array([1.0, 1.0])
    assert relative_error(np.array([1.1, 0.9]), m, np.array([True, True])) == pytest.approx(0.1)


def test_bad_options_name_the_field():
    with pytest.raises(ParamError) as e:
        DiagnosisOptions(candidates=("telepathy",)).check()
    assert e.value.field == "candidates"
    with pytest.raises(ParamError) as e:
        DiagnosisOptions(calibrate={"modulus": (5.0, 1.0)}).check()
    assert e.value.field == "calibrate"
    # fixed values and calibration bounds are checked against the scenario's own table
    with pytest.raises(ParamError) as e:
        DiagnosisOptions(fixed={"widht": 0.02}).check()
    assert e.value.field == "fixed" and "widht" in e.value.reason
    with pytest.raises(ParamError) as e:
        DiagnosisOptions(calibrate={"friction": (0.1, 2e3), "cor": (0.5, 2.0)}).check()
    assert e.value.field == "calibrate" and "cor" in e.value.reason
    assert DiagnosisOptions(fixed={"width": "8e-3"}).check().fixed == {"width": 8e-3}  # coerced (CLI strings)
    ms = synthesize(FIXED, {"modulus": 8e3}, TESTS, simulate=toy_simulate)
    with pytest.raises(ParamError) as e:
        run_diagnosis(ms, DiagnosisOptions(holdout=("nope",)), simulate=toy_simulate)
    assert e.value.field == "holdout"


class _PackingsFail:
    """A stand-in whose common packings cannot be made (e.g. too soft to carry their weight)."""

    def __call__(self, jobs, progress=None):
        return toy_simulate(jobs, progress)

    def make_packings(self, params, seeds, folder):
        raise RuntimeError("genesis of case p0_1 failed: runaway overlap")


def test_failed_common_packings_name_the_modulus_they_were_made_at():
    # the packings are made at the calibration box's (geometric) middle: sqrt(1e3 · 1e5) = 1e4 Pa
    ms = synthesize(FIXED, {"modulus": 8e3}, TESTS, simulate=toy_simulate)
    with pytest.raises(
        RuntimeError,
        match=r"runaway overlap; the common packings are made at the middle of the calibration box \(modulus = 1e\+04\)",
    ):
        run_diagnosis(
            ms,
            DiagnosisOptions(fixed=FIXED, calibrate={"modulus": (1e3, 1e5)}, seeds=2, samples=4, iterations=1),
            simulate=_PackingsFail(),
        )


def test_a_gain_must_beat_the_packing_noise_of_the_mean_of_the_verification_packings():
    # The worked example's verified numbers (8 × 4 mm, seed law as baseline, two verification
    # packings): baseline 0.524 with packing spread 0.512, the size-free law 0.142, ΔBIC 32.
    # The absolute gain 0.382 is above 0.512/sqrt(2) = 0.362 (the noise of a mean of two
    # packings), below 0.512 (the old bar, one packing's spread): named now, vetoed before.
    from gelsweep.engine.diagnosis.analysis import justification

    v = justification(0.524, 0.142, 32.2, 0.512, 2)
    assert v["packing_noise"] == pytest.approx(0.512 / 2**0.5)
    assert v["beats_packing_noise"] and v["justified"]
    # with one packing's worth of averaging the same gain is within the noise
    assert not justification(0.524, 0.142, 32.2, 0.512, 1)["justified"]
    # the other two bars still hold on their own: ΔBIC below 6, or a relative gain below 10 %
    assert not justification(0.524, 0.142, 5.9, 0.0, 2)["justified"]
    assert not justification(0.524, 0.48, 32.2, 0.0, 2)["justified"]


# ---- the staged strategy (the cpu preset's search), on the same stand-in


def diagnose_staged(truth: dict, **opts):
    ms = synthesize(FIXED, {"modulus": 8e3, **truth}, TESTS, seeds=(1000,), noise=0.03, simulate=toy_simulate)
    o = DiagnosisOptions(fixed=FIXED, calibrate={"modulus": (1e3, 1e5)}, seeds=4, strategy="staged", points=3, **opts)
    return run_diagnosis(ms, o, simulate=toy_simulate)


@pytest.mark.parametrize(
    "candidate,param,value",
    [
        ("power_law_stiffness", "stiffness_exponent", 1.6),
        ("viscoelastic_contact", "relaxation_time", 3.0),
    ],
)
def test_staged_names_the_hidden_effect_with_an_interval(candidate, param, value):
    r = diagnose_staged({param: value})
    assert r["cause"] == candidate, [(c["name"], round(c["heldout_gain"], 3)) for c in r["candidates"]]
    assert r["parameters"][param] == pytest.approx(value, rel=0.25)
    lo, hi = r["intervals"][param]
    assert lo < r["parameters"][param] < hi
    # the stand-in's only noise besides the 3 % per point is a 2 % packing wiggle: intervals are narrow
    assert hi - lo < 0.5 * value
    assert r["heldout_gain"] > 0
    # the modulus is found by scaling: 2 baseline batches, then the candidates at the anchor modulus
    assert r["baseline"]["samples"] == 2 and r["baseline"]["modulus_scaling_error"] < 1e-9


def test_staged_baseline_interval_contains_the_modulus_and_names_nothing():
    r = diagnose_staged({})
    assert r["cause"] is None
    lo, hi = r["intervals"]["modulus"]
    assert lo < 8e3 < hi and hi / lo < 1.3


def test_a_detected_pattern_steers_its_candidate_off_the_null():
    # stiffening at large strain is the power law's signature: when it is found, every value
    # the power law is simulated at lies above m = 1 (two more than unsteered), and its
    # calibration cannot end at the null (the run that found the pattern and ended at m = 1.0)
    r = diagnose_staged({"stiffness_exponent": 1.6})
    assert {p["name"]: p["detected"] for p in r["patterns"]}["stiffening_at_large_strain"]
    c = {c["name"]: c for c in r["candidates"]}["power_law_stiffness"]
    assert c["steered_by"] == "stiffening_at_large_strain"
    simulated = [v for v in c["simulated_values"] if v != 1.0]
    # points + 2 steered, and the refinement at the fitted modulus (one more value, or the
    # emulator's new anchor when that modulus is far from the candidates')
    assert len(simulated) in (5, 6) and min(simulated) > 1.0
    (ref,) = c["refined_at"]
    assert ref["stiffness_exponent"] > 1.0 and ref["modulus"] > 0
    assert c["parameters"]["stiffness_exponent"] > 1.0 and not c["best_is_baseline"]
    # unsteered candidates get the plain number of values
    v = {c["name"]: c for c in r["candidates"]}["rolling_resistance"]
    assert v["steered_by"] is None and len([x for x in v["simulated_values"] if x != 0.0]) <= 3 + 1


def test_staged_writes_partial_results_after_every_batch():
    ms = synthesize(FIXED, {"modulus": 8e3}, TESTS, seeds=(1000,), noise=0.03, simulate=toy_simulate)
    seen = []
    o = DiagnosisOptions(
        fixed=FIXED, calibrate={"modulus": (1e3, 1e5)}, seeds=2, strategy="staged", candidates=("cohesion",)
    )
    r = run_diagnosis(ms, o, simulate=toy_simulate, partial=lambda d: seen.append(d))
    stages = [d["stage"] for d in seen]
    assert stages[0] == "candidates" and "verification" in stages
    assert "modulus" in seen[0]["baseline"] and "cohesion" in seen[-1]["candidates"]
    assert [d["simulations"] for d in seen] == sorted(d["simulations"] for d in seen)
    assert r["simulations"] == seen[-1]["simulations"] + 2 * 3 * 2  # + verification of 2 models


def test_filter_results_carry_intervals_too():
    r = diagnose({}, candidates=("power_law_stiffness",))
    lo, hi = r["intervals"]["modulus"]
    assert lo <= r["baseline"]["parameters"]["modulus"] <= hi


def test_staged_calibrates_the_modulus_only():
    with pytest.raises(ParamError) as e:
        DiagnosisOptions(strategy="staged", calibrate={"modulus": (1e3, 1e5), "friction": (0.1, 0.5)}).check()
    assert e.value.field == "calibrate"
    with pytest.raises(ParamError) as e:
        DiagnosisOptions(strategy="annealing").check()
    assert e.value.field == "strategy"


def test_periodic_cell_takes_rate_and_confining_stress_and_has_no_platens():
    from gelsweep.engine.diagnosis.analysis import _test_params
    from gelsweep.engine.diagnosis.measured import MeasuredTest

    o = DiagnosisOptions(scenario="periodic", fixed={"particles": 64}).check()
    assert "platen_friction" not in o.candidate_names() and "power_law_stiffness" in o.candidate_names()
    with pytest.raises(ParamError) as e:
        DiagnosisOptions(scenario="periodic", candidates=("platen_friction",)).check().candidate_names()
    assert e.value.field == "candidates"
    e_ = np.linspace(0.005, 0.05, 10)
    t = MeasuredTest("a", e_, e_, None, {"strain_rate": 1e-2, "seating_stress": 40.0, "height": 4e-3})
    p = _test_params(t, {"particles": 64}, "periodic")
    assert p["strain_rate"] == 1e-2 and p["confining_stress"] == 40.0
    assert "platen_speed" not in p and "height" not in p and "seating_stress" not in p
    # the walled test keeps its platen speed from the rate and its box height
    q = _test_params(t, {}, "compression")
    assert q["platen_speed"] == pytest.approx(1e-2 * 4e-3) and q["seating_stress"] == 40.0


def test_a_cause_within_the_packing_noise_of_the_best_is_picked_by_its_information_criterion():
    # held-out errors closer than the packing noise cannot tell two causes apart: the one
    # with the larger ΔBIC is named; one clearly better on held-out data is named whatever its ΔBIC
    from gelsweep.engine.diagnosis.staged import pick_cause

    a = {"name": "a", "heldout_error": 0.050, "delta_bic": 21.0}
    b = {"name": "b", "heldout_error": 0.051, "delta_bic": 28.6}
    c = {"name": "c", "heldout_error": 0.020, "delta_bic": 10.0}
    assert pick_cause([a, b], 0.01)["name"] == "b"
    assert pick_cause([a, b], 0.0)["name"] == "a"
    assert pick_cause([a, b, c], 0.01)["name"] == "c"
    assert pick_cause([], 0.01) is None
