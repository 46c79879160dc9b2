"""How well one test design pins one parameter: the per-packing scatter of its estimate.

A diagnosis's interval for a parameter is, at its core, t·s·√(1/n + 1/m) with s the scatter
of the estimates that single packings give (engine/diagnosis/staged.py, combine_interval).
This measures s before a diagnosis is run: every test of the design (one per value of
``--vary``) is simulated on ``--seeds`` packings at two values of the parameter, a and b.
Packing k's estimate is the linearised least-squares fit

    p̂_k = a + Σ_t w_t Σ_i (ȳ_ti(a) − y_kti(a)) S_kti / Σ_t w_t Σ_i S_kti²,
    S_kti = (y_kti(b) − y_kti(a)) / (b − a),

over the tests t and strain points i, each test weighted by w_t = 1/RMS(ȳ_t(a))² as the
diagnosis weights its relative errors; its sample standard deviation is s. Also printed:
the packing noise (RMS over points of the packings' standard deviation, relative to the
mean curve) and the sensitivity (relative change of the mean curve per unit parameter).
A design is worth a diagnosis when 1.66·s (t at 4 packings × √(1/4 + 1/4)) is well inside
the interval half-width wanted.

    python bench/identifiability.py --scenario periodic --set loading=biaxial --set particles=128 \
        --param rolling_friction --values 0.2,0.25 --vary confining_stress=10,20,40 --max-strain 0.1
    python bench/identifiability.py --scenario compression --set mode=unconfined --set adhesion=50 \
        --set width=8e-3 --param platen_friction --values 0.2,0.3 --vary height=4e-3,8e-3
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np


def estimates(y_a: np.ndarray, y_b: np.ndarray, a: float, b: float) -> np.ndarray:
    """Per packing, the linearised estimate (module docstring); y_*: (tests, packings, points)."""
    mean = y_a.mean(axis=1, keepdims=True)
    w = 1.0 / np.maximum(np.mean(mean**2, axis=2, keepdims=True), 1e-300)
    s = (y_b - y_a) / (b - a)
    num = np.sum(w * (mean - y_a) * s, axis=(0, 2))
    den = np.sum(w * s**2, axis=(0, 2))
    return a + num / den


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="periodic", choices=["periodic", "compression"])
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--param", required=True, help="the parameter whose estimate is measured")
    ap.add_argument("--values", required=True, help="a,b: the two values it is simulated at")
    ap.add_argument("--vary", required=True, metavar="NAME=V1,V2,...", help="one test per value (SI)")
    ap.add_argument("--max-strain", type=float, default=0.05)
    ap.add_argument("--points", type=int, default=20, help="strain points per curve")
    ap.add_argument("--seeds", type=int, default=6)
    ap.add_argument("--first-seed", type=int, default=2000)
    ap.add_argument("--jobs", type=int, default=None)
    ap.add_argument("--out", default="", help="JSON file (default: bench/results/identifiability_<param>.json)")
    args = ap.parse_args(argv)

    from gelsweep.engine.diagnosis.analysis import EngineSimulator
    from gelsweep.engine.diagnosis.commands import default_jobs

    fixed = {"modulus": 5e3, "friction": 0.5, "max_inertial_number": 1e-3, "strain_rate": 1e-2}
    if args.scenario == "compression":
        fixed = {k: v for k, v in fixed.items() if k != "strain_rate"}
    for item in args.sets:
        k, v = item.split("=", 1)
        fixed[k] = v  # text: the scenario's validation converts it, as `gelsweep diagnose --set` does
    fixed["max_strain"] = args.max_strain
    a, b = (float(v) for v in args.values.split(","))
    vname, vvals = args.vary.split("=", 1)
    conds = [float(v) for v in vvals.split(",")]
    seeds = [args.first_seed + k for k in range(args.seeds)]
    jobs = [(dict(fixed, **{vname: c, args.param: v}), s) for c in conds for v in (a, b) for s in seeds]
    sim = EngineSimulator(args.scenario, "cpu", args.jobs or default_jobs())
    t0 = time.perf_counter()
    runs = sim(jobs)
    wall = time.perf_counter() - t0
    if any(r is None for r in runs):
        why = sorted(set(getattr(sim, "errors", {}).values()))
        raise SystemExit(f"{sum(r is None for r in runs)} of {len(runs)} simulations failed: {'; '.join(why)}")
    eps = np.linspace(args.max_strain / args.points, args.max_strain, args.points)
    y = np.array([np.interp(eps, r[0], r[1]) for r in runs]).reshape(len(conds), 2, len(seeds), args.points)
    y_a, y_b = y[:, 0], y[:, 1]
    est = estimates(y_a, y_b, a, b)
    mean = y_a.mean(axis=1)
    rms = np.sqrt(np.mean(mean**2, axis=1))
    noise = np.sqrt(np.mean(y_a.std(axis=1, ddof=1) ** 2, axis=1)) / rms
    sens = np.sqrt(np.mean(((y_b - y_a).mean(axis=1) / (b - a)) ** 2, axis=1)) / rms
    out = {
        "scenario": args.scenario,
        "fixed": fixed,
        "param": args.param,
        "values": [a, b],
        "tests": {vname: conds},
        "packings": len(seeds),
        "estimates": est.tolist(),
        "estimate_std": float(np.std(est, ddof=1)),
        "half_width_at_4_and_4_packings": float(2.353 * np.std(est, ddof=1) * np.sqrt(0.5)),
        "packing_noise_per_test": noise.tolist(),
        "mean_curves_at_a_Pa": {"strain": eps.tolist(), "stress_Pa": mean.tolist()},
        "sensitivity_per_unit_per_test": sens.tolist(),
        "simulations": len(jobs),
        "particle_steps": sim.particle_steps,
        "wall_time_s": wall,
        "machine": f"{platform.machine()}, {platform.processor() or 'cpu'}",
    }
    print(
        f"{args.param} at {a:g} ({vname} {vvals}, strain {args.max_strain:g}): per-packing estimate "
        f"std {out['estimate_std']:.4g} (half-width at 4+4 packings {out['half_width_at_4_and_4_packings']:.4g}); "
        f"noise {', '.join(f'{v:.3f}' for v in noise)}; sensitivity per unit {', '.join(f'{v:.3g}' for v in sens)}; "
        f"{len(jobs)} simulations, {wall:.0f} s"
    )
    path = Path(args.out or Path(__file__).parent / "results" / f"identifiability_{args.param}.json")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
