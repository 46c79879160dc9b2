"""Angle of repose: the heap of a released column (SPEC §7)."""

from __future__ import annotations

import numpy as np

from engine import scenarios
from engine.scenarios import Case
from engine.scenarios.repose import free_surface_angle

SC = scenarios.get("repose")
SMALL = dict(column_width=3e-3, column_height=6e-3, floor_width=30e-3, max_time=0.6)


def test_surface_fit_recovers_a_known_slope():
    # discs stacked on a 30° triangle: the fitted flanks must give 30° within the
    # bin quantisation (bin width 2r over a flank of ~10 bins: < 1°)
    r = 0.1
    xs, ys = [], []
    for x in np.arange(-10, 10.01, 2 * r):
        top = (10 - abs(x)) * np.tan(np.radians(30))
        for y in np.arange(r, max(top, r) + 1e-9, 2 * r):
            xs.append(x)
            ys.append(y)
    m = free_surface_angle(np.array(xs), np.array(ys) - r + r, np.full(len(xs), r), 2 * r)
    assert abs(m["repose_angle_deg"] - 30.0) < 1.0


def test_friction_steepens_the_heap(device):
    # free-rolling discs (no rolling resistance) spread far; Coulomb friction still
    # orders the heaps: μ = 0.5 stands higher and steeper than μ = 0.05
    cases = [Case("rough", SC.validate({**SMALL}), 1), Case("smooth", SC.validate({**SMALL, "friction": 0.05, "wall_friction": 0.05}), 1)]
    rough, smooth = SC.run(cases, device=device)
    assert rough.status == smooth.status == "done", (rough.error, smooth.error)
    assert rough.metrics["heap_height_m"] > smooth.metrics["heap_height_m"]
    assert rough.metrics["repose_angle_deg"] > smooth.metrics["repose_angle_deg"]
    assert rough.metrics["runout_m"] > SMALL["column_width"] / 2


def test_rolling_resistance_raises_the_heap_to_realistic_angles(device):
    # free-rolling discs make a low heap (~8° here); with elastic-plastic rolling resistance
    # the heap stands at the 20-40° that DEM studies with rolling resistance report for
    # μ = 0.5 (e.g. Zhou et al. 2002; Ai et al. 2011), steeper for larger μ_r
    base = {**SMALL, "friction": 0.5}
    cases = [Case(f"mu_r={m}", SC.validate({**base, "rolling_friction": m}), 1) for m in (0.0, 0.1, 0.3)]
    free, some, much = SC.run(cases, device=device)
    assert free.status == some.status == much.status == "done", (free.error, some.error, much.error)
    a0, a1, a3 = (r.metrics["repose_angle_deg"] for r in (free, some, much))
    assert a0 < 15.0
    assert 20.0 <= a1 <= 40.0
    assert a3 > a1
    assert much.metrics["runout_m"] < free.metrics["runout_m"]
