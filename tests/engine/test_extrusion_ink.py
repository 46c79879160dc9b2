"""The extrusion scenario's cohesive ink: holds at rest, flows under the piston, mass balance, regime flags, HB fit."""

from __future__ import annotations

import math

import numpy as np
import pytest
from dem_helpers import TINY_SYRINGE

from gelsweep.engine import scenarios
from gelsweep.engine.params import ParamError
from gelsweep.engine.rheology import bootstrap_herschel_bulkley, fit_herschel_bulkley, herschel_bulkley, slot_wall_form
from gelsweep.engine.scenarios import Case
from gelsweep.engine.scenarios.extrusion import HOLD_LIMIT

SC = scenarios.get("extrusion")
TINY = TINY_SYRINGE  # ~210 discs of r = 10 µm, a 5-diameter needle, a short fast stroke


@pytest.fixture(scope="module")
def ink_runs():
    """One batch: the default ink, the same grains without cohesion, the ink behind a piston too weak
    to push it, and packing 2 with the outlet lowered slowly (the default) and pulled away at once."""
    cases = [
        Case("ink", SC.validate(dict(TINY)), 1),
        Case("dry", SC.validate({**TINY, "adhesion": 0.0}), 1),
        Case("weak_piston", SC.validate({**TINY, "max_piston_pressure": 10.0}), 1),
        Case("ink_seed2", SC.validate(dict(TINY)), 2),
        Case("ink_seed2_sudden", SC.validate({**TINY, "release_falls": 0.0}), 2),
    ]
    return {r.id: r for r in SC.run(cases, "cpu")}


def test_the_ink_holds_at_rest_and_the_cohesionless_fill_drains(ink_runs):
    ink, dry = ink_runs["ink"].metrics, ink_runs["dry"].metrics
    # the rest lasts one free-fall time of the syringe height, sqrt(2H/g), rounded up to a step
    assert ink["rest_time_s"] >= ink["fall_time_s"] > 0
    assert ink["rest_time_s"] == pytest.approx(ink["fall_time_s"], abs=ink["dt_s"])
    # the hold criterion: under 1 % of the ink leaves the needle with the piston still.
    # Packing 1 holds (0 %); packing 0 of this syringe loses 1.3 % and is flagged, packing 2
    # 0.36 % (1.9 % with the outlet pulled away at once; docs/extrusion.md): the test is of the
    # mechanism, on a packing that holds
    assert ink["extruded_fraction_at_rest"] < HOLD_LIMIT
    assert ink["ink_holds_at_rest"] is True and ink["ink_regime"] == "extrudes"
    # without cohesion the frictionless grains run out like an hourglass: 18 % of this fill
    # in one fall time on CPU (16 % with the outlet pulled away at once), far over the limit
    # whatever the packing
    assert dry["extruded_fraction_at_rest"] > 5 * HOLD_LIMIT
    assert dry["ink_holds_at_rest"] is False and dry["ink_regime"] == "drains_at_rest"
    assert "drains at rest" in dry["ink_message"] and "adhesion" in dry["ink_message"]


def test_the_outlet_lowered_slowly_lets_the_plug_hang_where_pulled_away_it_drips(ink_runs):
    slow, sudden = ink_runs["ink_seed2"].metrics, ink_runs["ink_seed2_sudden"].metrics
    # the outlet is lowered one mean diameter over one fall time, then removed; the hold is
    # tested over a full fall time after that
    assert slow["release_time_s"] == pytest.approx(slow["fall_time_s"], abs=slow["dt_s"])
    assert slow["rest_time_s"] == pytest.approx(slow["fall_time_s"], abs=slow["dt_s"])
    assert sudden["release_time_s"] == 0.0
    # the fill rests on the closed outlet with its plug's weight (~0.07 mN here); lowered slowly,
    # the wall has left the plug when it is removed: the plug hangs by the ink's own tension
    assert slow["outlet_force_open_N"] > 0.0
    assert slow["outlet_force_removed_N"] < 0.1 * slow["outlet_force_open_N"]
    # pulled away at once (the former protocol) the plug drops into near free fall, its contacts
    # open and 1.9 % of this packing leaves the tip; lowered slowly, 0.36 % (docs/extrusion.md)
    assert sudden["extruded_fraction_at_rest"] > HOLD_LIMIT and sudden["ink_regime"] == "drains_at_rest"
    assert slow["extruded_fraction_at_rest"] < HOLD_LIMIT and slow["ink_regime"] == "extrudes"


def test_the_ink_flows_under_the_piston_at_the_rate_it_sweeps(ink_runs):
    m = ink_runs["ink"].metrics
    assert m["piston_pressure_limited"] is False and m["ink_blocked"] is False
    assert m["piston_contact_fraction"] == 1.0 and m["gravity_drained"] is False
    # continuity ρ t φ B v, within 25 % as in test_extrusion.py (φ is the fill's mean, the
    # flow a few grains per sample); the ink flows only because it is pushed
    assert m["extrusion_rate_kg_per_s"] == pytest.approx(m["continuity_rate_kg_per_s"], rel=0.25)
    assert m["piston_pressure_mean_Pa"] > 0
    assert m["extruded_mass_kg"] - m["extruded_mass_at_rest_kg"] > 0.1 * m["initial_mass_kg"]


def test_ink_mass_is_conserved_per_world(ink_runs):
    for r in ink_runs.values():
        m, s = r.metrics, {k: np.array(v, float) for k, v in r.series["extrusion"].items()}
        m0 = m["initial_mass_kg"]
        # barrel + needle + extruded = initial at the end of the rest and at every sample; the
        # float32 sums of ~200 masses of relative rounding 6e-8 stay within 1e-5
        at_rest = m["barrel_mass_at_rest_kg"] + m["needle_mass_at_rest_kg"] + m["extruded_mass_at_rest_kg"]
        assert at_rest == pytest.approx(m0, rel=1e-5) and m["rest_mass_balance_error"] < 1e-5
        total = s["barrel_mass_kg"] + s["needle_mass_kg"] + s["extruded_mass_kg"]
        np.testing.assert_allclose(total, m0, rtol=1e-5)
        assert m["mass_balance_error"] < 1e-5
        # what left at rest is still counted as extruded when the piston starts
        assert s["extruded_mass_kg"][0] >= m["extruded_mass_at_rest_kg"] - 1e-5 * m0


def test_an_ink_that_does_not_flow_at_the_largest_piston_pressure_is_flagged(ink_runs):
    r = ink_runs["weak_piston"]
    m = r.metrics
    assert r.status == "done"
    # the default ink needs ~100 Pa in this needle (ink case above); a 10 Pa piston stops
    # before it extrudes 1 % of the ink
    assert m["piston_pressure_limited"] is True and m["ink_blocked"] is True
    assert m["ink_regime"] == "blocked"
    assert "does not flow" in m["ink_message"] and "max_piston_pressure" in m["ink_message"]
    assert ink_runs["ink"].metrics["piston_pressure_mean_Pa"] > 10.0


@pytest.mark.parametrize(
    "name,value,reason",
    [
        ("rest_falls", -1.0, ">= 0"),
        ("release_falls", -1.0, ">= 0"),
        ("max_piston_pressure", 0.0, "> 0"),
        ("adhesion", -5.0, ">= 0"),
    ],
)
def test_bad_ink_parameters_are_refused(name, value, reason):
    with pytest.raises(ParamError) as e:
        SC.validate({name: value})
    assert e.value.field == name and reason in e.value.reason


def test_herschel_bulkley_fit_recovers_a_closed_form_curve():
    p_y, k, n = 40.0, 3.0e5, 0.45
    q = np.geomspace(1e-9, 2e-8, 7)  # m³/s, over a decade
    # exact points: the fit returns the parameters to solver precision
    f = fit_herschel_bulkley(q, herschel_bulkley(q, p_y, k, n))
    assert f["yield_pressure_Pa"] == pytest.approx(p_y, rel=1e-4)
    assert f["consistency"] == pytest.approx(k, rel=1e-3)
    assert f["flow_index"] == pytest.approx(n, rel=1e-4)
    # 2 % noise on 8 seeds' curves: the 95 % intervals contain the truth. At this noise the
    # standard errors are a few per cent of P_y and n, and a miss has a 5 % chance per
    # parameter: the seed of the generator is fixed, so the test is deterministic.
    rng = np.random.default_rng(3)
    curves = [(q, herschel_bulkley(q, p_y, k, n) * (1 + 0.02 * rng.standard_normal(len(q)))) for _ in range(8)]
    f = fit_herschel_bulkley(np.concatenate([c[0] for c in curves]), np.concatenate([c[1] for c in curves]))
    assert f["yield_pressure_lo_Pa"] < p_y < f["yield_pressure_hi_Pa"]
    assert f["flow_index_lo"] < n < f["flow_index_hi"]
    assert f["consistency_lo"] < k < f["consistency_hi"]
    # the bootstrap over the 8 curves brackets the pooled estimate, and its width is that of
    # the covariance interval within a factor 3 (8 seeds give few distinct resamples:
    # its percentiles are rough, so no coverage claim is tested)
    b = bootstrap_herschel_bulkley(curves, n_boot=100)
    assert b["resamples"] >= 90
    for name, lo, hi in (
        ("yield_pressure_Pa", "yield_pressure_lo_Pa", "yield_pressure_hi_Pa"),
        ("flow_index", "flow_index_lo", "flow_index_hi"),
    ):
        assert b[f"{name}_lo"] <= f[name] <= b[f"{name}_hi"]
        assert 1 / 3 < (b[f"{name}_hi"] - b[f"{name}_lo"]) / (f[hi] - f[lo]) < 3
    # a Bingham-free power law (P_y = 0) sits on the bound, not below it
    f0 = fit_herschel_bulkley(q, herschel_bulkley(q, 0.0, k, n))
    assert f0["yield_pressure_Pa"] == pytest.approx(0.0, abs=1e-3)
    # slot wall variables: τ_y = P_y d/(2L), n unchanged
    w = slot_wall_form(fit_herschel_bulkley(q, herschel_bulkley(q, p_y, k, n)), d=2e-4, length=1e-3, thickness=1.0)
    assert w["yield_stress_Pa"] == pytest.approx(p_y * 0.1, rel=1e-4)
    assert w["flow_index"] == pytest.approx(n, rel=1e-4)
    with pytest.raises(ValueError):
        fit_herschel_bulkley(q[:3], herschel_bulkley(q[:3], p_y, k, n))


@pytest.mark.slow
def test_the_engine_flow_curve_has_a_yield_pressure():
    # piston speeds over a decade, two packings each (6 worlds of ~210 discs, ~3e5 steps); the ink's pressure rises with the rate
    # and extrapolates to a positive pressure at zero rate (a yield stress), where the
    # cohesionless fill drains at rest and has none to measure
    speeds = (2e-3, 6e-3, 20e-3)
    cases = [
        Case(f"v{v:g}_s{s}", SC.validate({**TINY, "piston_speed": v, "piston_travel": 0.08e-3}), s)
        for v in speeds
        for s in (1, 2)
    ]
    res = SC.run(cases, "cpu")
    assert all(r.status == "done" for r in res), [r.error for r in res if r.status != "done"]
    # every push ran its course (a packing may lose a few grains at rest, flagged, ~2 % at
    # seed 2: its push is still a flow curve point)
    assert not any(r.metrics["piston_pressure_limited"] for r in res)
    q = np.array([r.metrics["piston_flow_rate_m3_per_s"] for r in res])
    p = np.array([r.metrics["piston_pressure_mean_Pa"] for r in res])
    f = fit_herschel_bulkley(q, p)
    summary = {k: f[k] for k in ("yield_pressure_Pa", "yield_pressure_lo_Pa", "flow_index", "rmse_Pa")}
    # the pressure rises with the rate: the fastest push needs more than the slowest
    assert p[q == q.max()].mean() > p[q == q.min()].mean(), (q, p)
    # a yield pressure, not a power law through the origin (whose fit sits on P_y = 0): the
    # extrapolation to zero rate keeps a large part of the slowest push's pressure. With 6
    # points the 95 % interval of P_y is ~±50 Pa wide and may reach 0 (the bench's 12
    # points: 1-86 Pa, docs/extrusion.md), so the test asks for the estimate, not the interval.
    assert f["yield_pressure_Pa"] > 0.3 * p.min(), (summary, p)
    assert math.isfinite(f["yield_pressure_lo_Pa"]) and 0 < f["flow_index"] <= 3, summary
