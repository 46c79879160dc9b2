"""The seed's whole study as one command: its four compression sweeps and its syringe grid, timed.

The sweeps are the example specs (examples/cor_sweep.yaml, friction_sweep.yaml,
stiffness_ratio_sweep.yaml, particle_size.yaml: restitution, friction, stiffness ratio and
particle size, 3 seeds each) and the syringe grid (examples/extrusion_grid.yaml: 4 nozzle
diameters × 3 needle lengths, here with 3 seeds as the sweeps). All compression cases run as
one batch and the grid as another, each in one launch sequence on the device; the script
prints each part's cases, particles, particle-steps and wall time, the total, and writes JSON.

    python bench/thesis.py --device cuda                     # the seed's sizes: a GPU's work
    python bench/thesis.py --device cuda --seeds 1 --limit 4 # a quick look: 4 cases a part

``--limit N`` keeps the first N cases of each part (not the study). On a CPU even one case a
part takes many minutes: the seed's specimens are large and its platen is slow.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SWEEPS = ("cor_sweep", "friction_sweep", "stiffness_ratio_sweep", "particle_size")
GRID = "extrusion_grid"


def cases_of(name: str, seeds: int):
    from gelsweep.engine import scenarios
    from gelsweep.engine.scenarios import Case
    from gelsweep.engine.spec import expand, load_spec_file

    spec = load_spec_file(ROOT / "examples" / f"{name}.yaml").model_copy(update={"seeds": seeds})
    sc = scenarios.get(spec.scenario)
    return sc, [Case(f"{name}_{k}", c.params, c.seed) for k, c in enumerate(expand(spec, sc, 100000))]


def run_part(label: str, sc, cases, device: str) -> dict:
    import warp as wp

    t = time.perf_counter()
    last = [0.0]

    def progress(frac: float, msg: str) -> None:
        if time.perf_counter() - last[0] > 20:  # a line every 20 s: a long run shows where it is
            last[0] = time.perf_counter()
            print(f"  {label}: {frac:.0%} after {last[0] - t:.0f} s ({msg})", flush=True)

    results = sc.run(cases, device=device, progress=progress)
    wp.synchronize_device(device)
    wall = time.perf_counter() - t
    steps = sum(int(r.metrics.get("particle_steps") or 0) for r in results)
    row = {
        "part": label,
        "cases": len(cases),
        "done": sum(r.status == "done" for r in results),
        "particles": sum(int(r.metrics.get("particle_count") or 0) for r in results),
        "particle_steps": steps,
        "wall_s": wall,
        "particle_steps_per_s": steps / wall if wall > 0 else None,
        "errors": sorted({str(r.error) for r in results if r.status != "done"})[:5],
    }
    print(
        f"{label}: {row['done']}/{row['cases']} cases done, {row['particles']} particles, "
        f"{steps:.3e} particle-steps in {wall:.1f} s ({row['particle_steps_per_s'] or 0:.3e}/s)",
        flush=True,
    )
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cuda")
    ap.add_argument("--seeds", type=int, default=3, help="random packings per swept value (the seed's 3)")
    ap.add_argument("--limit", type=int, default=0, help="keep the first N cases of each part (smoke runs)")
    ap.add_argument("--json", default=None, help="output file (default bench/results/thesis_<device>.json)")
    args = ap.parse_args(argv)
    import warp as wp

    wp.config.quiet = True
    dev = wp.get_device(args.device)
    compression, grid = [], []
    sc_c = sc_e = None
    for name in SWEEPS:
        sc_c, cases = cases_of(name, args.seeds)
        compression += cases[: args.limit] if args.limit else cases
    sc_e, grid = cases_of(GRID, args.seeds)
    grid = grid[: args.limit] if args.limit else grid
    out = {
        "benchmark": "thesis",
        "device": args.device,
        "device_name": dev.name if dev.is_cuda else (platform.processor() or platform.machine()),
        "warp": wp.__version__,
        "seeds": args.seeds,
        "limit": args.limit,
        "parts": [],
    }
    path = Path(args.json) if args.json else ROOT / "bench" / "results" / f"thesis_{args.device}.json"
    t0 = time.perf_counter()
    for label, sc, cases in (("compression sweeps", sc_c, compression), ("syringe grid", sc_e, grid)):
        out["parts"].append(run_part(label, sc, cases, args.device))
        out["total_wall_s"] = time.perf_counter() - t0
        path.write_text(json.dumps(out, indent=1))
    print(f"the seed's study: {out['total_wall_s']:.1f} s on {out['device_name']}; wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
