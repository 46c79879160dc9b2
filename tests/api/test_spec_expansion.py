"""Spec expansion: grid and zip order, ranges, seeds, and every rejected input with its path."""

import pytest
from fake_scenario import FakeScenario

from gelsweep.api.spec import SpecError, StudySpec, count_cases, expand

SC = FakeScenario()


def cases_of(spec: dict, limit: int = 1000):
    return expand(StudySpec.model_validate(spec), SC, limit)


def error_of(spec: dict, limit: int = 1000) -> dict:
    with pytest.raises(SpecError) as e:
        cases_of(spec, limit)
    return e.value.errors[0]


def test_grid_is_every_combination_last_axis_fastest():
    cs = cases_of({"scenario": "fake", "sweep": {"cor": [0.2, 0.4], "friction": [0.0, 0.1, 0.2]}})
    assert [(c.params["cor"], c.params["friction"]) for c in cs] == [
        (0.2, 0.0),
        (0.2, 0.1),
        (0.2, 0.2),
        (0.4, 0.0),
        (0.4, 0.1),
        (0.4, 0.2),
    ]
    assert cs[4].origin == {"cor": 1, "friction": 1}


def test_zip_pairs_axes_and_base_and_defaults_fill_the_rest():
    cs = cases_of(
        {
            "scenario": "fake",
            "base": {"particles": 80},
            "combine": "zip",
            "sweep": {"cor": [0.2, 0.4], "friction": [0.3, 0.5]},
        }
    )
    assert [(c.params["cor"], c.params["friction"], c.params["particles"]) for c in cs] == [
        (0.2, 0.3, 80),
        (0.4, 0.5, 80),
    ]
    assert cs[0].params["stiffness_ratio"] == 0.5  # the scenario's default


def test_range_includes_both_ends_and_seeds_multiply():
    cs = cases_of({"scenario": "fake", "sweep": {"cor": {"start": 0.2, "stop": 1.0, "num": 5}}, "seeds": 3})
    assert len(cs) == 15
    assert sorted({round(c.params["cor"], 12) for c in cs}) == [0.2, 0.4, 0.6, 0.8, 1.0]
    assert [c.seed for c in cs[:3]] == [0, 1, 2]


def test_no_sweep_is_one_case_per_seed():
    assert len(cases_of({"scenario": "fake", "seeds": 2})) == 2


@pytest.mark.parametrize(
    "spec, loc, words",
    [
        ({"sweep": {"cor": [0.2, 0.6, 1.5]}}, ["sweep", "cor", 2], "<= 1"),
        ({"base": {"cor": 1.5}}, ["base", "cor"], "<= 1"),
        ({"base": {"cor": 0.0}}, ["base", "cor"], "> 0"),
        ({"sweep": {"stiffness_ratio": [0.5, 0.0]}}, ["sweep", "stiffness_ratio", 1], "> 0"),
        ({"base": {"friction": -0.1}}, ["base", "friction"], ">= 0"),
        ({"sweep": {"cor": []}}, ["sweep", "cor"], "empty axis"),
        ({"sweep": {"cor": {"start": 0.2, "stop": 1.0, "num": 0}}}, ["sweep", "cor", "num"], ">= 1"),
        ({"sweep": {"cor": {"start": 0.2, "stop": 1.0}}}, ["sweep", "cor", "num"], "missing"),
        ({"sweep": {"cor": {"start": "a", "stop": 1.0, "num": 2}}}, ["sweep", "cor", "start"], "finite number"),
        ({"sweep": {"cor": 0.5}}, ["sweep", "cor"], "list of values"),
        ({"sweep": {"cor": [0.2, [0.3]]}}, ["sweep", "cor", 1], "expected a number"),
        ({"sweep": {"cor": [0.2, 0.4], "friction": [0.1]}, "combine": "zip"}, ["sweep"], "equal length"),
        ({"base": {"cor": "abc"}}, ["base", "cor"], "expected a number"),
        ({"base": {"particles": 2.5}}, ["base", "particles"], "whole number"),
        ({"base": {"viscosity": 1.0}}, ["base", "viscosity"], "unknown parameter"),
        ({"sweep": {"viscosity": [1.0]}}, ["sweep", "viscosity", 0], "unknown parameter"),
        ({"base": {"cor": 0.5}, "sweep": {"cor": [0.2]}}, ["sweep", "cor"], "either fixed or swept"),
        ({"base": {"radius": 0.02}}, ["base", "radius"], "cannot fit"),
        (
            {"sweep": {"cor": {"start": 0.1, "stop": 1.0, "num": 11}, "friction": {"start": 0, "stop": 1, "num": 10}}},
            ["sweep"],
            "limit is 100",
        ),
    ],
)
def test_rejected_with_field_path_and_reason(spec, loc, words):
    err = error_of({"scenario": "fake", **spec}, limit=100)
    assert err["loc"] == loc
    assert words in err["msg"]


def test_one_error_per_bad_value():
    with pytest.raises(SpecError) as e:
        cases_of({"scenario": "fake", "sweep": {"cor": [1.5, 0.5, 2.0], "friction": [0.1, 0.2]}})
    assert [x["loc"] for x in e.value.errors] == [["sweep", "cor", 0], ["sweep", "cor", 2]]


def test_limit_counts_seeds_and_is_checked_before_expansion():
    spec = StudySpec.model_validate(
        {
            "scenario": "fake",
            "sweep": {"cor": {"start": 0.1, "stop": 1, "num": 1000}, "friction": {"start": 0, "stop": 1, "num": 1000}},
        }
    )
    assert count_cases(spec) == 1_000_000
    with pytest.raises(SpecError, match="1000000 cases"):
        expand(spec, SC, 10)
    assert count_cases(StudySpec.model_validate({"scenario": "fake", "sweep": {"cor": [0.2, 0.4]}, "seeds": 3})) == 6
