"""What the model cannot follow (engine/diagnosis/limits.py): a measured curve past a model's
strain range is fitted over the range it can follow and the rest is named; a stress no
simulation reaches, and simulations that all fail, are said plainly."""

from __future__ import annotations

import numpy as np
import pytest

from gelsweep.engine.diagnosis import DiagnosisOptions, run_diagnosis, write_report
from gelsweep.engine.diagnosis.limits import fit_within_reach, strain_reach, unreached
from gelsweep.engine.diagnosis.measured import MeasuredSet, MeasuredTest
from gelsweep.engine.params import ParamError


def _test(tid, emax, n=26, stress_scale=1e3):
    e = np.linspace(0.0, emax, n)
    return MeasuredTest(tid, e, stress_scale * e * (1 + 5 * e), conditions={"platen_speed": 1e-5})


def test_a_curve_past_the_linear_laws_range_is_cut_there_and_the_cut_is_named():
    ms = MeasuredSet([_test("deep", 0.5), _test("short", 0.08)], "m.csv")
    cut, notes = fit_within_reach(ms, DiagnosisOptions(candidates=("power_law_stiffness",)))
    deep, short = cut.tests
    assert deep.max_strain <= 0.1 and deep.max_strain > 0.09 and len(deep.strain) == 6  # 0, 0.02, ... 0.1
    assert np.array_equal(short.strain, ms.tests[1].strain)  # inside the range: as measured
    (note,) = notes
    assert note["test_id"] == "deep" and note["kind"] == "strain"
    assert "measured to strain 0.5" in note["message"] and "past what the model can follow" in note["message"]
    assert "fits strain 0-0.1" in note["message"] and "contact_law=tatara" in note["message"]


def test_the_tatara_law_follows_to_its_own_range():
    assert strain_reach({"contact_law": "tatara"})[0] == 0.6
    ms = MeasuredSet([_test("a", 0.5), _test("b", 0.8)])
    cut, notes = fit_within_reach(ms, DiagnosisOptions(fixed={"contact_law": "tatara"}, candidates=()))
    assert cut.tests[0].max_strain == 0.5 and cut.tests[1].max_strain <= 0.6
    assert [n["test_id"] for n in notes] == ["b"]


def test_a_set_the_model_cannot_follow_at_all_is_refused_by_name():
    ms = MeasuredSet([MeasuredTest("x", [0.0, 0.2, 0.4, 0.6], [0.0, 1.0, 2.0, 3.0])])
    with pytest.raises(ParamError) as e:
        fit_within_reach(ms, DiagnosisOptions(candidates=()))
    assert e.value.field == "measured" and "cannot follow" in e.value.reason


def test_unreached_stress_and_failed_simulations_are_named():
    strain = [0.0, 0.05, 0.1]
    result = {
        "cause": None,
        "curves": [
            {
                "test_id": "low",
                "strain": strain,
                "measured_Pa": [0.0, 500.0, 1000.0],
                "baseline_Pa": [0.0, 50.0, 100.0],
            },
            {"test_id": "dead", "strain": strain, "measured_Pa": [0.0, 5.0, 10.0], "baseline_Pa": [None, None, None]},
            {"test_id": "cut", "strain": strain, "measured_Pa": [0.0, 5.0, 10.0], "baseline_Pa": [0.0, 5.0, None]},
            {"test_id": "fine", "strain": strain, "measured_Pa": [0.0, 5.0, 10.0], "baseline_Pa": [0.0, 5.2, 9.7]},
        ],
    }
    notes = {(n["test_id"], n["kind"]): n["message"] for n in unreached(result)}
    assert set(notes) == {("low", "stress"), ("dead", "failed"), ("cut", "failed")}
    assert "at most 100 Pa" in notes[("low", "stress")] and "1e+03 Pa" in notes[("low", "stress")]
    assert "every simulation" in notes[("dead", "failed")]
    assert "end at strain 0.05" in notes[("cut", "failed")]


def test_a_diagnosis_of_a_deep_curve_simulates_only_what_it_can_follow_and_reports_the_rest(tmp_path):
    # a stand-in engine that records the strain it is asked to reach: with the linear law no
    # simulation is asked past 0.1 (before, each was asked to 1.02 × 0.5 and, in the engine,
    # failed with runaway overlap part-way)
    asked = []

    def simulate(jobs, progress=None):
        out = []
        for p, seed in jobs:
            asked.append(p["max_strain"])
            e = np.arange(0.0, p["max_strain"] + 1e-12, p["strain_increment"])
            out.append((e, 0.3 * p["modulus"] * e * (1 + 0.01 * np.sin(50 * e + seed))))
        return out

    ms = MeasuredSet([_test("A", 0.5, n=51), _test("B", 0.4, n=41)], "deep.csv")
    o = DiagnosisOptions(
        calibrate={"modulus": (1e3, 1e5)}, candidates=("power_law_stiffness",), seeds=1, samples=6, iterations=1
    )
    result = run_diagnosis(ms, o, simulate=simulate)
    assert max(asked) <= 0.1 * 1.02 + 1e-12
    assert {n["test_id"] for n in result["limits"] if n["kind"] == "strain"} == {"A", "B"}
    assert all(max(c["strain"]) <= 0.1 for c in result["curves"])
    write_report(result, tmp_path)
    text = (tmp_path / "report.md").read_text()
    assert "## What the model cannot follow" in text and "test A: measured to strain 0.5" in text


def test_with_the_large_deformation_candidate_a_deep_curve_is_fitted_to_its_range():
    # the tatara candidate follows to 0.6: a curve to 0.5 is fitted whole, and the note says
    # the linear baseline follows it to 0.1 only (its samples past that fail and count as misfits)
    ms = MeasuredSet([_test("deep", 0.5)])
    cut, notes = fit_within_reach(ms, DiagnosisOptions(candidates=("large_deformation",)))
    assert cut.tests[0].max_strain == 0.5
    (note,) = notes
    assert "baseline" in note["message"] and "to 0.1 only" in note["message"]


def test_large_deformation_and_bond_strength_candidates():
    from gelsweep.engine import scenarios
    from gelsweep.engine.diagnosis.candidates import Dimension, candidate_space

    base = scenarios.get("compression").validate({})
    dims = [Dimension("modulus", 1e3, 1e5, log=True)]
    scale = {"durations_s": [10.0], "stress_Pa": 1e3, "radius_m": 2e-4}
    tat = candidate_space("large_deformation", dims, base, scale)
    assert tat.fixed == {"contact_law": "tatara"} and tat.added == ("contact_law",) and tat.null is None
    bond = candidate_space("bond_strength", dims, base, scale)
    assert bond.added == ("bond_tensile_strength",) and bond.null is None  # bonds off is no strength
    assert bond.fixed == {"bond_modulus": base["modulus"]}
    d = bond.dims[-1]
    assert d.name == "bond_tensile_strength" and d.log and d.low == pytest.approx(10.0) and d.high == pytest.approx(3e3)
    # the engine takes both: bond_shear_strength 0 is the tensile strength
    from gelsweep.engine.bonds import bonds_from

    b = bonds_from(scenarios.get("compression").validate({"bond_modulus": 3.9e3, "bond_tensile_strength": 42.0}))
    assert b.shear_strength == 42.0
