"""Extrusion scenario: closed walls, mass balance, piston contact, flow continuity, validation."""

from __future__ import annotations

import numpy as np
import pytest
from dem_helpers import TINY_SYRINGE

from gelsweep.engine import scenarios
from gelsweep.engine.geometry import REGIONS
from gelsweep.engine.params import ParamError
from gelsweep.engine.scenarios import Case
from gelsweep.engine.scenarios.extrusion import PISTON_GAP, REST, ExtrusionBatch, syringe_from

SC = scenarios.get("extrusion")
TINY = TINY_SYRINGE  # ~210 discs of r = 10 µm, a 5-diameter needle, a short fast stroke


def tiny_case(cid="tiny", seed=1, **over):
    return Case(cid, SC.validate({**TINY, **over}), seed)


@pytest.fixture(scope="module")
def tiny_run():
    """One tiny world run step by step, with snapshots of genesis and extrusion."""
    eb = ExtrusionBatch([SC.build(tiny_case())], "cpu")
    b, sim = eb.batch, eb.sim
    sy = eb.worlds[0].syringe
    snaps = {"genesis": [], "extrude": []}
    while sim.steps_taken < eb.max_steps:
        sim.steps(250)
        phase = int(eb.progress.numpy()["phase"][0])
        snap = (b.state.particle_x.numpy().copy(), b.state.particle_active.numpy().copy())
        snaps["extrude" if phase >= REST else "genesis"].append(snap)  # the outlet is open from the rest on
        if b.state.world_status.numpy()[0] != 0:
            break
    out = eb.collect(0.0)[0]
    return eb, sy, snaps, out


def inside_syringe(sy, x, tol):
    """Whether centres lie inside the walls: |x| <= half-width(y) - r·(1 - overlap) for y >= 0."""
    y = x[:, 1]
    hw = sy.half_width(np.maximum(y, 0.0))
    return np.abs(x[:, 0]) <= hw + tol


def test_walls_are_closed_material_leaves_only_through_the_outlet(tiny_run):
    eb, sy, snaps, out = tiny_run
    assert out["status"] == "done", out.get("error")
    rmax = eb.worlds[0].cfg["max_radius"]
    y_top = sy.y_fill_top
    # a disc touching a wall has its centre a radius minus its overlap from it; overlaps stay
    # below overlap_limit·r = 0.5 r, so the centre is at least 0.5·r_min inside: tolerance 0
    for x, active in snaps["genesis"]:
        assert active.all(), "a particle left the closed syringe during genesis"
        assert (x[:, 1] > -0.5 * rmax).all() and (x[:, 1] < y_top).all()
        assert inside_syringe(sy, x, 0.0).all()
    assert snaps["extrude"], "extrusion never started"
    for x, active in snaps["extrude"]:
        # above the cone's top only: the cohesive ink's deposit piles up beside the needle's
        # tip, outside the bore but above y = 0, where it is not a grain through a wall
        up = active.astype(bool) & (x[:, 1] >= sy.y_barrel_bottom)
        assert inside_syringe(sy, x[up], 0.0).all(), "a particle crossed a barrel, cone or needle wall"
        # removed particles left the domain below the needle exit (off the substrate), never sideways from the barrel
        assert (x[~active.astype(bool), 1] < 0.0).all()


def test_mass_is_conserved_and_material_is_extruded(tiny_run):
    _, _, _, out = tiny_run
    s = {k: np.array(v, float) for k, v in out["series"]["extrusion"].items()}
    m0 = out["metrics"]["initial_mass_kg"]
    total = (
        s["barrel_mass_kg"] + s["needle_mass_kg"] + s["in_flight_mass_kg"] + s["deposited_mass_kg"] + s["lost_mass_kg"]
    )
    # every particle is in exactly one category; the float32 sums of ~200 masses of
    # relative rounding 6e-8 each stay within 1e-5 of the initial mass
    np.testing.assert_allclose(total, m0, rtol=1e-5)
    assert out["metrics"]["extruded_mass_kg"] > 0.1 * m0
    assert out["metrics"]["deposited_mass_kg"] > 0.0
    assert np.all(np.diff(s["extruded_mass_kg"]) >= -1e-5 * m0), "extruded mass must not decrease"


def test_piston_force_is_zero_until_it_meets_the_material_then_rises(tiny_run):
    eb, _, _, out = tiny_run
    p = eb.worlds[0].params
    s = {k: np.array(v, float) for k, v in out["series"]["extrusion"].items()}
    t, f = s["time_s"], s["piston_force_N"]
    # the piston starts PISTON_GAP·r above the highest particle: no contact before gap/v
    t_meet = PISTON_GAP * p["radius"] / p["piston_speed"]
    assert np.all(f[t < t_meet] == 0.0)
    assert f[0] == 0.0
    half = len(f) // 2
    assert f[half:].mean() > 0.0 and f.max() > 0.0
    assert f[half:].mean() > f[: max(1, len(f) // 10)].mean()


def test_steady_flow_rate_equals_piston_displacement_rate(tiny_run):
    _, _, _, out = tiny_run
    m = out["metrics"]
    # continuity: in steady state the extruded mass rate is ρ·t·φ·B·v (the piston sweeps
    # area B·v per second of material at packing fraction φ). φ is the whole fill's mean
    # (cone and needle pack looser than the barrel) and the flow is discrete (a few
    # particles per sample), so allow 25 %.
    assert m["extrusion_rate_kg_per_s"] == pytest.approx(m["continuity_rate_kg_per_s"], rel=0.25)
    assert 0.6 < m["packing_fraction"] < 0.92  # 2D random discs: ~0.82 dense, hexagonal 0.907


def test_region_series_and_metrics_are_filled(tiny_run):
    _, _, _, out = tiny_run
    m, s = out["metrics"], out["series"]["extrusion"]
    for r in REGIONS:
        assert m[f"{r}_force_N"] > 0.0, r
        assert -1.0 <= m[f"{r}_mu_c"] <= 1.0
        assert len(s[f"{r}_N"]) == len(s["time_s"]) == m["samples"]
    # under the loaded piston the needle's force chains lean to the axis (seed eq 5.1: μ_c > 0)
    assert m["center_mu_c"] > 0.0
    f = out["series"]["force_field"]
    assert len(f["x_m"]) == m["field_nx"] * m["field_ny"]
    assert np.nanmax(np.array(f["mean_force_N"], float)) > 0.0
    # a metric named as a parameter would replace the input in the results tables
    assert m["particle_count"] > 0 and not {p.name for p in SC.params} & set(m), sorted(
        {p.name for p in SC.params} & set(m)
    )


def test_validation_names_the_field():
    with pytest.raises(ParamError) as e:
        SC.validate({"nozzle_diameter": 60e-6})  # 60/(2·10·1.2) = 2.5 < 3 particles across
    assert e.value.field == "nozzle_diameter"
    with pytest.raises(ParamError) as e:
        SC.validate({"needle_length": 5e-3, "fill_height": 8e-3, "domain_height": 6e-3})
    assert e.value.field == "needle_length"
    with pytest.raises(ParamError) as e:
        # 1 mm of fill cannot fill a 5 mm needle of 200 µm (1 mm²) plus the cone (0.24 mm²)
        SC.validate({"needle_length": 5e-3, "fill_height": 1e-3})
    assert e.value.field == "fill_height"
    for name in (
        "radius",
        "needle_length",
        "barrel_width",
        "piston_speed",
        "standoff",
        "fill_height",
        "sample_interval",
    ):
        for bad in (0.0, -1e-3):
            with pytest.raises(ParamError) as e:
                SC.validate({name: bad})
            assert e.value.field == name
    with pytest.raises(ParamError) as e:
        SC.validate({"barrel_width": 0.2e-3})  # narrower than the 200 µm needle
    assert e.value.field == "barrel_width"
    with pytest.raises(ParamError) as e:
        SC.validate({"cone_angle": 90.0})
    assert e.value.field == "cone_angle"


def test_default_geometry_passes_validation_and_fits_the_seed_grid():
    for d in (200e-6, 300e-6, 400e-6, 500e-6):
        for L in (0.25e-3, 0.5e-3, 1e-3):
            p = SC.validate({"nozzle_diameter": d, "needle_length": L})
            sy = syringe_from(p)
            # the four monitoring bands are disjoint and ordered top to bottom
            boxes = sy.regions()
            assert all(boxes[k, 1] >= boxes[k + 1, 3] for k in range(3)), (d, L)
            assert sy.cone_height > 0


def test_a_failed_case_fails_alone():
    good = tiny_case("good", fill_height=0.15e-3, piston_travel=0.02e-3)
    bad = Case("bad", dict(good.params, timestep_factor=4.0), 1)  # 4× the critical step: explodes
    res = SC.run([bad, good])
    assert res[0].status == "failed" and res[0].error
    assert res[1].status == "done", res[1].error


@pytest.mark.slow
def test_seed_protocol_without_cohesion_drains_by_gravity():
    # the seed's syringe at its 1 mm/s with Table 4 contacts and no cohesion (adhesion 0,
    # not the scenario's cohesive ink): the piston
    # sweeps ρ·t·φ·B·v ≈ 1140·1·0.75·1e-3·1e-3 ≈ 0.9 g/s while a 200 µm needle drains a
    # frictionless fill under gravity faster (2D Beverloo, W ∝ ρ_b sqrt(g) (d - k·2r)^1.5
    # ≈ 1-3 g/s), so the piston loses the material: a regime flag, not a failure.
    # ~2400 discs × ~3e5 steps: minutes on one CPU core.
    r = SC.run([Case("seed", SC.validate({"adhesion": 0.0}), 0)])[0]
    assert r.status == "done", r.error
    m = r.metrics
    assert m["gravity_drained"] and m["piston_contact_fraction"] < 0.5
    assert m["extrusion_rate_kg_per_s"] > m["continuity_rate_kg_per_s"]
    assert m["mass_balance_error"] < 1e-5
