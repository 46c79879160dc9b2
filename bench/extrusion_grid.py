"""Wall time of the seed's syringe study run as ONE batch, against one case at a time.

The grid is 4 nozzle diameters (200, 300, 400, 500 µm) × 3 needle lengths (0.25, 0.5,
1 mm) × N packing seeds at the scenario's default (seed) particle size, built exactly as

    gelsweep run extrusion --sweep nozzle_diameter=200e-6,300e-6,400e-6,500e-6 \\
        --sweep needle_length=0.25e-3,0.5e-3,1e-3 --seeds 3

does (gelsweep.engine.cli.expand_cli_cases → Scenario.validate → Case) and run through the same
``Scenario.run``. Three timings:

- warm-up: Warp's kernel compile (or load from its kernel cache) and first launch, on
  a 1-world batch stepped a few times, so neither timed run below pays for it;
- grid: the whole batch, from ``Scenario.run`` in to results out (host build, device
  arrays, stepping until every world is done, collection);
- single: the first grid case alone, the one-case-at-a-time figure. Running the grid
  one case at a time costs about cases × its wall, so the batched speed-up is
  cases × single wall / grid wall; the particle-steps/s ratio is the same comparison
  per unit of work (worlds of the grid take different numbers of steps).

Particle-steps: per world, steps × particles from the case metrics (the grid keeps
stepping the batch until its slowest world is done; finished worlds are not counted).

    python bench/extrusion_grid.py --device cuda
    python bench/extrusion_grid.py --device cpu --seeds 1 --set radius=20e-6 --set piston_speed=1e-2
"""

from __future__ import annotations

import argparse
import datetime
import json
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

NOZZLE_DIAMETERS = ("200e-6", "300e-6", "400e-6", "500e-6")  # m
NEEDLE_LENGTHS = ("0.25e-3", "0.5e-3", "1e-3")  # m


def device_name(device: str) -> str:
    import warp as wp

    if device == "cpu":
        try:
            for line in Path("/proc/cpuinfo").read_text().splitlines():
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
        except OSError:
            pass
        return platform.processor() or platform.machine()
    return wp.get_device(device).name


def git_state() -> dict:
    """Commit and uncommitted engine/ changes of the checkout that ran (None where git is not there)."""
    import subprocess

    root = Path(__file__).resolve().parents[1]

    def git(*a):
        try:
            return subprocess.run(
                ["git", *a], cwd=root, capture_output=True, text=True, timeout=10, check=True
            ).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return None

    dirty = git("status", "--porcelain", "--", "engine")
    return {"commit": git("rev-parse", "HEAD"), "engine_uncommitted": None if dirty is None else dirty.splitlines()}


def warm_up(case, device: str) -> dict:
    """Compile/load and first-launch every kernel of an extrusion step on a 1-world batch."""
    import warp as wp

    from gelsweep.engine.scenarios.extrusion import ExtrusionBatch, _build

    t0 = time.perf_counter()
    eb = ExtrusionBatch([_build(case)], device)
    build_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    eb.sim.steps(1)  # records a 1-step graph, loading (compiling) every module the step uses, and replays it
    wp.synchronize_device(device)
    first_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    eb.sim.steps(1)
    wp.synchronize_device(device)
    second_s = time.perf_counter() - t0
    return {"build_seconds": build_s, "first_call_seconds": first_s, "second_call_seconds": second_s}


def run_cases(sc, cases, device: str) -> dict:
    """One ``Scenario.run`` of ``cases`` as one batch; wall time and per-case steps."""
    from gelsweep.engine.scenarios.extrusion import _build

    t0 = time.perf_counter()
    results = sc.run(cases, device=device)
    wall = time.perf_counter() - t0
    rows = []
    for r in results:
        m = r.metrics
        steps = int(m.get("steps", 0))
        n = m.get("particle_count")
        if n is None:  # failed worlds report only their steps: rebuild (same seed) for the count
            try:
                n = _build(next(c for c in cases if c.id == r.id)).spec.n
            except Exception:  # noqa: BLE001 - a case that does not build took no steps
                n = 0
        rows.append(
            {
                "id": r.id,
                "nozzle_diameter_m": r.params["nozzle_diameter"],
                "needle_length_m": r.params["needle_length"],
                "seed": r.seed,
                "status": r.status,
                "error": r.error,
                "particles": int(n),
                "steps": steps,
                "particle_steps": steps * int(n),
                "gravity_drained": m.get("gravity_drained"),
                "ink_regime": m.get("ink_regime"),
                "extruded_fraction_at_rest": m.get("extruded_fraction_at_rest"),
                "piston_bottomed": m.get("piston_bottomed"),
                "piston_contact_fraction": m.get("piston_contact_fraction"),
                "mass_balance_error": m.get("mass_balance_error"),
            }
        )
    ps = sum(x["particle_steps"] for x in rows)
    done = [r for r in results if r.status == "done"]
    sim_wall = done[0].metrics.get("wall_time_s") if done else None
    return {
        "cases": len(results),
        "failed": sum(r.status != "done" for r in results),
        "particles": sum(x["particles"] for x in rows),
        "particle_steps": ps,
        "max_steps": max((x["steps"] for x in rows), default=0),
        "seconds": wall,
        "particle_steps_per_second": ps / wall if wall > 0 else float("nan"),
        # the stepping loop alone (engine's wall_time_s: no host build, no collection)
        "stepping_seconds": sim_wall,
        "stepping_particle_steps_per_second": ps / sim_wall if sim_wall else None,
        "per_case": rows,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    ap.add_argument("--seeds", type=int, default=3, help="packing seeds per (nozzle, needle) pair")
    ap.add_argument("--first-seed", type=int, default=0, help="seed of the first packing")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="extrusion parameter override (repeatable), as gelsweep run --set",
    )
    ap.add_argument("--out", default=None, help="output file (default bench/results/extrusion_grid_<device>.json)")
    ap.add_argument("--no-single", action="store_true", help="skip the one-case-alone run")
    args = ap.parse_args(argv)
    import warp as wp

    from gelsweep.engine import scenarios
    from gelsweep.engine.cli import expand_cli_cases
    from gelsweep.engine.params import ParamError

    wp.config.quiet = True
    if args.device == "cuda" and not wp.is_cuda_available():
        print("error: no CUDA device available", file=sys.stderr)
        return 2
    if args.seeds < 1:
        ap.error("--seeds must be at least 1")
    overrides = {}
    for s in args.set:
        if "=" not in s:
            ap.error(f"--set expects NAME=VALUE, got {s!r}")
        k, v = s.split("=", 1)
        overrides[k.strip()] = v.strip()
    sc = scenarios.get("extrusion")
    sweeps = [("nozzle_diameter", list(NOZZLE_DIAMETERS)), ("needle_length", list(NEEDLE_LENGTHS))]
    try:
        cases = expand_cli_cases(sc, overrides, sweeps, args.seeds, args.first_seed)
    except ParamError as e:
        print(f"error: parameter {e.field}: {e.reason}", file=sys.stderr)
        return 2
    path = Path(args.out) if args.out else Path(__file__).parent / "results" / f"extrusion_grid_{args.device}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    base = dict(cases[0].params)
    for n, _ in sweeps:
        base.pop(n)
    out = {
        "benchmark": "extrusion_grid",
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "device": args.device,
        "device_name": device_name(args.device),
        "warp": wp.__version__,
        "python": platform.python_version(),
        "platform": platform.platform(),
        "git": git_state(),
        "equivalent_cli": "gelsweep run extrusion"
        + "".join(f" --set {k}={v}" for k, v in overrides.items())
        + "".join(f" --sweep {n}={','.join(v)}" for n, v in sweeps)
        + f" --seeds {args.seeds} --first-seed {args.first_seed} --device {args.device}",
        "overrides": overrides,
        "sweeps": {n: [float(x) for x in v] for n, v in sweeps},
        "seeds": args.seeds,
        "first_seed": args.first_seed,
        "params": base,  # every parameter shared by the grid's cases (validated, defaults filled)
    }

    def save():
        path.write_text(json.dumps(out, indent=2))  # after every stage, so a cut-short run keeps its figures

    print(
        f"extrusion grid: {len(cases)} cases ({len(NOZZLE_DIAMETERS)} nozzles × {len(NEEDLE_LENGTHS)} needles × {args.seeds} seeds) on {args.device} ({out['device_name']}), warp {wp.__version__}",
        flush=True,
    )
    w = warm_up(cases[0], args.device)
    out["warmup"] = w
    out["kernel_cache_dir"] = (
        wp.config.kernel_cache_dir
    )  # set once Warp is initialised; a warm cache makes the warm-up a load, not a compile
    save()
    print(
        f"warm-up (kernel compile/load + first launch, 1 world): {w['first_call_seconds']:.2f} s (next step {w['second_call_seconds'] * 1e3:.1f} ms)",
        flush=True,
    )

    g = run_cases(sc, cases, args.device)
    out["grid"] = g
    save()
    print(
        f"grid: {g['cases']} cases, {g['failed']} failed, {g['particles']} particles, {g['particle_steps']:.3e} particle-steps in {g['seconds']:.1f} s: {g['particle_steps_per_second']:.3e} particle-steps/s",
        flush=True,
    )
    print(f"  {'id':>4} {'d [µm]':>6} {'L [mm]':>6} {'seed':>4} {'status':>6} {'particles':>9} {'steps':>8}  notes")
    for r in g["per_case"]:
        flags = [k for k in ("gravity_drained", "piston_bottomed") if r[k]]
        if r["ink_regime"] not in (None, "extrudes"):
            flags.append(r["ink_regime"])
        note = r["error"] or ", ".join(flags)
        print(
            f"  {r['id']:>4} {r['nozzle_diameter_m'] * 1e6:6.0f} {r['needle_length_m'] * 1e3:6.2f} {r['seed']:4d} {r['status']:>6} {r['particles']:9d} {r['steps']:8d}  {note}"
        )

    if not args.no_single:
        s = run_cases(sc, cases[:1], args.device)
        out["single"] = s
        n = g["cases"]
        out["speedup"] = {
            "one_at_a_time_seconds_estimate": n * s["seconds"],
            "wall": n * s["seconds"] / g["seconds"],
            "particle_steps_per_second": g["particle_steps_per_second"] / s["particle_steps_per_second"],
        }
        save()
        sp = out["speedup"]
        print(
            f"single case {cases[0].id} alone: {s['particle_steps']:.3e} particle-steps ({s['max_steps']} steps) in {s['seconds']:.1f} s: {s['particle_steps_per_second']:.3e} particle-steps/s"
            + (f", FAILED: {s['per_case'][0]['error']}" if s["failed"] else "")
        )
        print(
            f"batched speed-up: {n} × {s['seconds']:.1f} s = {sp['one_at_a_time_seconds_estimate']:.1f} s one at a time vs {g['seconds']:.1f} s batched = {sp['wall']:.2f}×; particle-steps/s ratio {sp['particle_steps_per_second']:.2f}×"
        )
    failed = [r for r in g["per_case"] if r["status"] != "done"]
    for r in failed:
        print(f"  case {r['id']} failed: {r['error']}")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
