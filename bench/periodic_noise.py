"""Packing noise against particle count: periodic cell vs walled compression (docs/periodic-cell.md).

For each size, ``--seeds`` packings are run in one batch; the noise at a strain is the
standard deviation of the stress over the packings relative to their mean, of the stress
itself and of its rise from the curve's start Δσ = σ(ε) - σ(0) (the part a mechanism acts on:
a periodic cell starts at the confining stress, a walled specimen near its seating stress).
The cost of a curve is its particle-steps and the batch's CPU (process) time over the seeds.
Noise at equal cost: averaging k packings divides the noise by √k, so the figure of merit
CV²·(particle-steps per curve) is the particle-steps that bring the noise to 100 %; the
lower, the better.

    PYTHONPATH=$PWD python bench/periodic_noise.py --seeds 8 --out /tmp/noise.json
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from gelsweep.engine import scenarios
from gelsweep.engine.scenarios import Case

COMMON = {"modulus": 5e3, "friction": 0.5, "max_strain": 0.05, "strain_increment": 1e-3, "max_inertial_number": 1e-3}
STRAINS = (0.01, 0.025, 0.05)


def walled(size: float) -> dict:
    """Compression box of width 2·size × height size [m] (20 mm × 10 mm: ~1000 discs)."""
    return {**COMMON, "width": 2 * size, "height": size, "wall_friction": 0.1, "trim": 0.8e-3}


def periodic(n: int, loading: str) -> dict:
    return {**COMMON, "particles": n, "loading": loading}


def measure(scenario: str, p: dict, seeds: int, first: int) -> dict:
    sc = scenarios.get(scenario)
    cases = [Case(f"s{s}", sc.validate(p), first + s) for s in range(seeds)]
    t0 = time.process_time()
    res = sc.run(cases)
    cpu = time.process_time() - t0
    done = [r for r in res if r.status == "done"]
    out = {
        "scenario": scenario,
        "params": {k: v for k, v in p.items() if k not in COMMON},
        "seeds": seeds,
        "done": len(done),
        "cpu_s_per_curve": cpu / seeds,
        "particles": float(np.mean([r.metrics["particle_count"] for r in done])),
        "particle_steps_per_curve": float(np.mean([r.metrics["particle_steps"] for r in done])),
    }
    for e in STRAINS:
        s = np.array(
            [np.interp(e, r.series["stress_strain"]["strain"], r.series["stress_strain"]["stress_Pa"]) for r in done]
        )
        s0 = np.array([r.series["stress_strain"]["stress_Pa"][0] for r in done])
        out[f"cv_stress@{e}"] = float(s.std(ddof=1) / s.mean())
        out[f"cv_rise@{e}"] = float((s - s0).std(ddof=1) / (s - s0).mean())
        out[f"mean_stress_Pa@{e}"] = float(s.mean())
    for key in ("modulus_1pct_Pa", "peak_stress_Pa"):
        v = np.array([r.metrics[key] for r in done])
        out[f"cv_{key}"] = float(v.std(ddof=1) / v.mean())
    out["merit_rise@0.05"] = out["cv_rise@0.05"] ** 2 * out["particle_steps_per_curve"]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--first-seed", type=int, default=100)
    ap.add_argument("--periodic-sizes", default="64,128,256,512,1024")
    ap.add_argument("--walled-sizes", default="3.5e-3,5e-3,7e-3,10e-3", help="box heights [m] (width twice)")
    ap.add_argument("--loadings", default="oedometric,biaxial")
    ap.add_argument("--out", default="")
    a = ap.parse_args()
    rows = []
    for loading in a.loadings.split(","):
        for n in (int(x) for x in a.periodic_sizes.split(",") if x):
            rows.append(measure("periodic", periodic(n, loading), a.seeds, a.first_seed))
            print(json.dumps(rows[-1]), flush=True)
    for h in (float(x) for x in a.walled_sizes.split(",") if x):
        rows.append(measure("compression", walled(h), a.seeds, a.first_seed))
        print(json.dumps(rows[-1]), flush=True)
    if a.out:
        with open(a.out, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
