"""The front page's demo is a meaningful result of the seed's COR study: quasi-static, a tall
specimen, several packings per restitution."""

import numpy as np
import pytest

from gelsweep.api.demo import DEMO_SPEC
from gelsweep.api.spec import StudySpec, expand
from gelsweep.engine import scenarios

SC = scenarios.get("compression")
QUASI_STATIC = 1e-3  # compression's bound on inertial_number_max for quasi_static (README, step 3)


def demo_cases():
    return expand(StudySpec.model_validate(DEMO_SPEC), SC, max_cases=100)


def test_demo_is_set_up_quasi_static_tall_and_with_seeds():
    cases = demo_cases()
    p = cases[0].params
    # the platen speed is set from the inertial number at the seating stress, below the bound
    assert 0 < p["max_inertial_number"] < QUASI_STATIC
    # the box holds many grains in height: a settled 2D packing of the target porosity keeps
    # ~80 % of it (porosity ~0.2 reached from 0.35), so H/d of 25 gives ~19 grains
    assert p["height"] / (2 * p["radius"]) >= 20
    assert DEMO_SPEC["seeds"] >= 3 and len(cases) == len(DEMO_SPEC["sweep"]["cor"]) * DEMO_SPEC["seeds"]


@pytest.mark.slow
def test_demo_results_are_quasi_static_and_show_the_packing_spread():
    # the demo as the worker runs it (one batch, CPU): about a minute
    from gelsweep.engine.scenarios import Case

    cases = [Case(f"{k:04d}", c.params, c.seed) for k, c in enumerate(demo_cases())]
    out = SC.run(cases, device="cpu")
    assert all(r.status == "done" for r in out), [r.error for r in out]
    for r in out:
        m = r.metrics
        assert m["quasi_static"] and m["inertial_number_max"] < QUASI_STATIC, m["inertial_number_max"]
        assert m["height_m"] / (2 * r.params["radius"]) > 15  # many grains tall
        assert 0 < m["modulus_1pct_Pa"] and 0 < m["modulus_Pa"]
    by_cor = {}
    for r in out:
        by_cor.setdefault(r.params["cor"], []).append(r.metrics["modulus_Pa"])
    means = {e: np.mean(v) for e, v in by_cor.items()}
    # quasi-static: the modulus does not follow cor beyond the packings' spread. The full-size
    # specimen (1020 discs) gave 2.05-2.13 kPa per cor; this narrow one measured 1.69-2.06 kPa
    assert all(np.std(v) > 0 for v in by_cor.values())  # three packings, three values
    assert 1.2e3 < min(means.values()) and max(means.values()) < 2.6e3
    # the range of five means of three packings each: about 2.3 σ of a mean (σ = sd/√3 for a
    # packing spread sd), 1.3 sd; 4 sd leaves room for correlated packings (measured: 2.5 sd)
    spread = np.mean([np.std(v, ddof=1) for v in by_cor.values()])
    assert max(means.values()) - min(means.values()) < 4 * spread
