"""Every spec in examples/ expands and validates against the engine's real scenarios (no simulation)."""

from pathlib import Path

import pytest

from gelsweep.api.client import load_spec
from gelsweep.api.registry import Registry, UnknownScenario
from gelsweep.api.spec import StudySpec, expand

EXAMPLES = sorted((Path(__file__).resolve().parents[2] / "examples").glob("*.yaml"))
SEED_STUDIES = {"cor_sweep", "friction_sweep", "stiffness_ratio_sweep", "particle_size", "extrusion_grid"}


def test_the_seed_studies_are_all_there():
    assert SEED_STUDIES <= {p.stem for p in EXAMPLES}


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_example_validates(path):
    spec = StudySpec.model_validate(load_spec(path))
    registry = Registry()
    try:
        scenario = registry.get(spec.scenario)
    except UnknownScenario:
        assert spec.scenario == "extrusion", "only the extrusion grid may wait for its scenario"
        pytest.skip("the extrusion scenario is not in the engine yet")
    cases = expand(spec, scenario, max_cases=10_000)
    assert len(cases) >= 5 and all(c.params == scenario.validate(c.params) for c in cases)
    if path.stem == "stiffness_ratio_sweep":
        assert sorted({c.params["stiffness_ratio"] for c in cases}) == [0.5, 1.5, 2.5, 3.5, 4.5]
    if path.stem == "particle_size":
        radii = sorted({c.params["radius"] for c in cases})
        assert radii[0] == pytest.approx(1e-4) and radii[-1] == pytest.approx(1e-3)
    if path.stem == "cor_sweep":
        assert sorted({c.params["cor"] for c in cases}) == [0.2, 0.4, 0.6, 0.8, 1.0]
