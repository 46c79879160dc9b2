"""Angle of repose: the heap of a released column (SPEC §7)."""

from __future__ import annotations

import numpy as np
import pytest

from gelsweep.engine import scenarios
from gelsweep.engine.scenarios import Case
from gelsweep.engine.scenarios.repose import free_surface_angle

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
    cases = [
        Case("rough", SC.validate({**SMALL}), 1),
        Case("smooth", SC.validate({**SMALL, "friction": 0.05, "wall_friction": 0.05}), 1),
    ]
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


def _example(name: str) -> dict:
    """The base parameters of a study spec in examples/."""
    from pathlib import Path

    import yaml

    spec = yaml.safe_load((Path(__file__).resolve().parents[2] / "examples" / f"{name}.yaml").read_text())
    assert spec["scenario"] == "repose" and set(spec["sweep"]) == {"vdw_law", "z0"}
    return spec["base"]


def test_the_z0_finding_holds_under_the_cutoff_law_only(device, tmp_path):
    # The seed's figure 12 (SPEC §4, §7), from examples/vdw_z0.yaml: ~92 grains of r = 0.2 mm
    # (sphere masses, A = 1e-19 J), Bond number Bo = A (r/2)/(6 z0²)/(m g) = 17.8 at 0.5 nm
    # and 4.45 at 1.0 nm. Under `cutoff` every contact holds Bo·mg of pull: at 0.5 nm the column
    # stands (measured over seeds 1-4: runout 1.73-1.81 mm, half the column's 3 mm width plus
    # ~r; asked: within one largest diameter, 0.48 mm, of it), at 1.0 nm it flows into a heap
    # (runout 3.6-4.9 mm, repose angle 20-32°; asked: past the column's full width, 15-40°).
    # Under `seed` a contact feels no vdW in overlap, and a pair crossing the gap band
    # (0, z0) gains an impulse of ~1.5 F(z0) z0/v ≈ 1e-6 of its momentum at the collapse's
    # v ~ 0.3 m/s: the column collapses as a dry one, at either z0. Its ramp sets a step
    # of 3e-7 s (15× shorter than the cut-off's), so those runs stop at 0.04 s, mid-collapse,
    # beside a dry column (no vdW) of the same packing (genesis runs dry): heights and runouts
    # agree within a grain (0.4 mm; measured ≤ 0.3 mm over seeds 1-2), where the 0.5 nm
    # cut-off column has not moved (runout 1.3 mm less).
    base = _example("vdw_z0")
    cases = [Case(f"cutoff-{z}", SC.validate({**base, "vdw_law": "cutoff", "z0": z}), 1) for z in (0.5e-9, 1e-9)]
    early = {**base, "max_time": 0.04}
    cases += [Case(f"seed-{z}", SC.validate({**early, "vdw_law": "seed", "z0": z}), 1) for z in (0.5e-9, 1e-9)]
    cases += [Case("dry", SC.validate({**early, "vdw": False}), 1)]
    res = {r.id: r for r in SC.run(cases, device=device)}
    assert all(r.status == "done" for r in res.values()), {k: r.error for k, r in res.items()}
    m = {k: r.metrics for k, r in res.items()}
    assert m["cutoff-5e-10"]["bond_number"] == pytest.approx(17.8, rel=0.01)
    assert m["cutoff-1e-09"]["bond_number"] == pytest.approx(4.45, rel=0.01)
    assert m["dry"]["bond_number"] == 0.0
    half, d_max = base["column_width"] / 2, 2 * base["radius"] * 1.2
    clump, heap = m["cutoff-5e-10"], m["cutoff-1e-09"]
    assert clump["still"] and clump["runout_m"] <= half + d_max, clump
    assert heap["still"] and heap["runout_m"] >= base["column_width"], heap
    assert 15.0 <= heap["repose_angle_deg"] <= 40.0, heap
    grain = 2 * base["radius"]
    for z in ("5e-10", "1e-09"):
        s = m[f"seed-{z}"]
        assert abs(s["runout_m"] - m["dry"]["runout_m"]) <= grain, (z, s, m["dry"])
        assert abs(s["heap_height_m"] - m["dry"]["heap_height_m"]) <= grain, (z, s, m["dry"])
        assert s["runout_m"] > clump["runout_m"] + 2 * grain, (z, s, clump)
    # the report's heaps carry each run's Bond number and law
    SC.write_report(list(res.values()), tmp_path, ["vdw_law", "z0"])
    assert (tmp_path / "heaps.png").stat().st_size > 0
