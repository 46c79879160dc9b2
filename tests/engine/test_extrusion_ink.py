"""The extrusion scenario's cohesive ink: holds at rest, flows under the piston, mass balance, regime flags, HB fit."""

from __future__ import annotations

import math

import numpy as np
import pytest
import warp as wp
from dem_helpers import TINY_SYRINGE

from gelsweep.engine import scenarios
from gelsweep.engine.params import ParamError
from gelsweep.engine.rheology import bootstrap_herschel_bulkley, fit_herschel_bulkley, herschel_bulkley, slot_wall_form
from gelsweep.engine.scenarios import Case
from gelsweep.engine.scenarios.extrusion import HOLD_LIMIT, world_inventory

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
    # the hold criterion: under 1 % of the ink drips from the needle with the piston still, and
    # what is below the tip does not keep growing. Packing 1: 1.0 % of the ink hangs below the
    # tip, a meniscus held by the plug's contacts, none of it dripped and none creeping
    assert ink["dripped_fraction_at_rest"] < 0.1 * HOLD_LIMIT
    assert ink["creep_fraction_per_fall"] < 0.1 * HOLD_LIMIT
    assert ink["dripped_fraction_at_rest"] <= ink["extruded_fraction_at_rest"] < 2 * HOLD_LIMIT
    assert ink["ink_holds_at_rest"] is True and ink["ink_regime"] == "extrudes"
    # without cohesion the frictionless grains run out like an hourglass: 18 % of this fill
    # in one fall time on CPU, far over the limit whatever the packing, and it has dripped
    # (fallen away from the tip), not hung from it
    assert dry["dripped_fraction_at_rest"] > 5 * HOLD_LIMIT
    assert dry["dripped_fraction_at_rest"] > 0.8 * dry["extruded_fraction_at_rest"]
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
    # pulled away at once (the former protocol) the plug drops and 1.9 % of this packing sags
    # below the tip; lowered slowly, 0.36 %. In this short needle neither drips nor creeps: both
    # hang from the tip and hold (the 1 mm needle below is where a sudden release drips)
    assert sudden["extruded_fraction_at_rest"] > 3 * slow["extruded_fraction_at_rest"]
    for m in (slow, sudden):
        assert m["dripped_fraction_at_rest"] < HOLD_LIMIT and m["creep_fraction_per_fall"] < HOLD_LIMIT
        assert m["ink_regime"] == "extrudes"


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
        # what dripped is part of what is below the tip; the rest of it hangs there
        assert 0.0 <= m["dripped_mass_at_rest_kg"] <= m["extruded_mass_at_rest_kg"] * (1 + 1e-6)
        hanging = m["extruded_fraction_at_rest"] - m["dripped_fraction_at_rest"]
        assert m["hanging_fraction_at_rest"] == pytest.approx(hanging, abs=1e-12)
        total = s["barrel_mass_kg"] + s["needle_mass_kg"] + s["extruded_mass_kg"]
        np.testing.assert_allclose(total, m0, rtol=1e-5)
        assert m["mass_balance_error"] < 1e-5
        # what left at rest is still counted as extruded when the piston starts
        assert s["extruded_mass_kg"][0] >= m["extruded_mass_at_rest_kg"] - 1e-5 * m0


def test_an_ink_that_does_not_flow_at_the_largest_piston_pressure_is_flagged(ink_runs):
    r = ink_runs["weak_piston"]
    m = r.metrics
    assert r.status == "done"
    # the default ink needs ~130 Pa in this needle (ink case above); a 10 Pa piston stops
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
    # every push ran its course (a packing whose ink fails the hold at rest is flagged, and
    # its push is still a flow curve point)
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


@pytest.fixture(scope="module")
def long_needle_runs():
    """A 1 mm needle of 400 µm at the CPU grid's size (r = 20 µm, ~590 discs), packing 1, at the
    100 Pa adhesion with which its plug dripped when the outlet was pulled away at once."""
    p = {"radius": 20e-6, "piston_speed": 1e-2, "nozzle_diameter": 400e-6, "needle_length": 1e-3, "adhesion": 100.0}
    cases = [
        Case("slow", SC.validate(dict(p)), 1),
        Case("sudden", SC.validate({**p, "release_falls": 0.0}), 1),
    ]
    return {r.id: r.metrics for r in SC.run(cases, "cpu")}


def test_a_hanging_meniscus_holds_where_a_dripping_plug_drains(long_needle_runs):
    slow, sudden = long_needle_runs["slow"], long_needle_runs["sudden"]
    # pulled away at once, the plug falls: 7 % of the ink has left the tip (falling, or nearer the
    # substrate than the tip) and the ink still runs out at ~19 % per fall time at the rest's end
    assert sudden["dripped_fraction_at_rest"] > HOLD_LIMIT
    assert sudden["creep_fraction_per_fall"] > HOLD_LIMIT
    assert sudden["ink_regime"] == "drains_at_rest" and "dripped" in sudden["ink_message"]
    # lowered slowly, ~1.8 % of the ink sags below the tip (one to two grain rows of this wide
    # needle) and stays there: nothing has dripped and nothing flows in the rest's second half.
    # Counting everything below the tip (the former criterion) would call this a drain
    assert slow["extruded_fraction_at_rest"] > HOLD_LIMIT
    assert slow["dripped_fraction_at_rest"] < 0.1 * HOLD_LIMIT
    assert slow["creep_fraction_per_fall"] < 0.1 * HOLD_LIMIT
    assert slow["hanging_fraction_at_rest"] == pytest.approx(slow["extruded_fraction_at_rest"], abs=1e-3 * HOLD_LIMIT)
    assert slow["ink_holds_at_rest"] is True and slow["ink_regime"] == "extrudes"


def test_the_inventory_tells_a_hanging_grain_from_a_dripped_one():
    # world_inventory on six hand-placed grains of equal mass, one per case of its rule: in the
    # barrel, in the needle, below the tip touching a neighbour (hanging), below the tip touching
    # nothing (falling), below the drip height, removed from the domain
    y_drip = -1.5e-4  # half a 0.3 mm stand-off below the tip at y = 0

    @wp.kernel
    def inventory(
        act: wp.array(dtype=int),
        x: wp.array(dtype=wp.vec2),
        r: wp.array(dtype=float),
        one: wp.array(dtype=float),
        nc: wp.array(dtype=int),
        out: wp.array(dtype=float),
    ):
        # needle: half-width 0.1 mm up to y = 1 mm; barrel: half-width 0.5 mm above y = 1.25 mm
        inv = world_inventory(0, 6, 1e-4, 1e-3, 5e-4, 1.25e-3, y_drip, act, x, r, r, one, nc, 1000.0, 1.0, 0)
        for k in range(7):
            out[k] = inv[k]

    pos = [(0.0, 1.5e-3), (0.0, 0.5e-3), (0.0, -0.5e-4), (2e-5, -0.5e-4), (0.0, -2.5e-4), (0.0, 0.5e-3)]
    arrays = [
        wp.array([1, 1, 1, 1, 1, 0], dtype=int, device="cpu"),
        wp.array(pos, dtype=wp.vec2, device="cpu"),
        wp.full(6, 1e-5, dtype=float, device="cpu"),
        wp.ones(6, dtype=float, device="cpu"),
        wp.array([3, 2, 2, 0, 1, 0], dtype=int, device="cpu"),
    ]
    out = wp.zeros(7, dtype=float, device="cpu")
    wp.launch(inventory, dim=1, inputs=arrays, outputs=[out], device="cpu")
    top, barrel, needle, extruded, active, coordination, dripped = out.numpy()
    m = 1000.0 * math.pi * 1e-5**2 * 1.0  # a disc's ρπr²t
    assert barrel == pytest.approx(m) and needle == pytest.approx(m)
    assert extruded == pytest.approx(4 * m)  # everything not in the syringe, the removed grain too
    assert dripped == pytest.approx(3 * m)  # all of it but the hanging grain
    assert active == pytest.approx(5 * m) and coordination == pytest.approx(8 / 5)
