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
    # a metric named as a parameter would replace the input in the results tables
    assert rough.metrics["particle_count"] > 0 and not {p.name for p in SC.params} & set(rough.metrics)


def test_rolling_resistance_raises_the_heap_to_realistic_angles(device):
    # free-rolling discs make a low heap (~4° here); with elastic-plastic rolling resistance
    # the heap stands at the 20-40° that DEM studies with rolling resistance report for
    # μ = 0.5 (e.g. Zhou et al. 2002; Ai et al. 2011), steeper for larger μ_r. One heap of
    # ~100 discs is one sample of a noisy angle: over seeds 1-6 (CPU) 20.4-31.8° at μ_r = 0.1
    # (mean 25.9°, sd 4.1°) and 30.1-40.1° at 0.3 (mean 34.8°, sd 3.9°), and a CUDA run's
    # seed 1 gave 17.3° where the CPU's gave 24.7°. So the means of six heaps are tested:
    # their standard error is 4.1/sqrt(6) ≈ 1.7°, and the 20° bound and the 0.1 → 0.3 rise
    # (8.9°, error ~2.4°) sit ~3.5 errors from failing.
    base = {**SMALL, "friction": 0.5}
    seeds = range(1, 7)
    cases = [Case(f"{m}-{s}", SC.validate({**base, "rolling_friction": m}), s) for m in (0.0, 0.1, 0.3) for s in seeds]
    res = SC.run(cases, device=device)
    assert all(r.status == "done" for r in res), [r.error for r in res]
    by = {m: [r for r in res if r.id.startswith(f"{m}-")] for m in (0.0, 0.1, 0.3)}
    a0, a1, a3 = (np.mean([r.metrics["repose_angle_deg"] for r in by[m]]) for m in (0.0, 0.1, 0.3))
    assert a0 < 15.0
    assert 20.0 <= a1 <= 40.0, a1
    assert a3 > a1
    assert np.mean([r.metrics["runout_m"] for r in by[0.3]]) < np.mean([r.metrics["runout_m"] for r in by[0.0]])
