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
