"""Cost of one diagnosis: wall time, CPU time, simulations and particle-steps.

Makes "measured" curves with the engine (``gelsweep synthesize``'s defaults of the preset,
a hidden effect given by --set), then diagnoses them with every candidate and prints what
it took, batch by batch, and the diagnosis's answer. The load of the machine (1-minute
load average before and after) is recorded: on a shared machine wall time is unreliable,
CPU time (this process and its children) less so.

    python bench/diagnosis.py --preset cpu --set relaxation_time=3
    python bench/diagnosis.py --preset cpu --strategy filter --samples 8 --iterations 2   # the old search
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def cpu_seconds() -> float:
    """User + system CPU seconds of this process and its finished children."""
    s = resource.getrusage(resource.RUSAGE_SELF)
    c = resource.getrusage(resource.RUSAGE_CHILDREN)
    return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE", help="hidden truth")
    ap.add_argument("--modulus", type=float, default=5e3, help="true contact modulus [Pa]")
    ap.add_argument("--strategy", default=None, choices=["filter", "staged"])
    ap.add_argument("--seeds", type=int, default=None, help="calibration packings")
    ap.add_argument("--samples", type=int, default=None)
    ap.add_argument("--iterations", type=int, default=None)
    ap.add_argument("--points", type=int, default=None)
    ap.add_argument("--refine", type=int, default=None, help="refinement batches (staged)")
    ap.add_argument(
        "--measured-packings", type=float, default=None, help="the data's specimens' worth (default: its seeds)"
    )
    ap.add_argument("--jobs", type=int, default=None)
    ap.add_argument("--candidates", default="", help="comma-separated (default: all)")
    ap.add_argument("--label", default="", help="suffix of the result file")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results"))
    a = ap.parse_args(argv)

    from gelsweep.engine.diagnosis import run_diagnosis
    from gelsweep.engine.diagnosis.analysis import EngineSimulator
    from gelsweep.engine.diagnosis.commands import default_jobs, diagnose_options
    from gelsweep.engine.diagnosis.presets import get_preset
    from gelsweep.engine.diagnosis.synthetic import synthesize

    jobs = a.jobs or default_jobs()
    pre = get_preset(a.preset)
    truth = {"modulus": a.modulus}
    for s in a.sets:
        k, v = s.split("=", 1)
        truth[k] = float(v)
    syn = pre.synthesize
    scenario = pre.options.get("scenario", "compression")
    tests = [{"id": f"rate{r:g}", "strain_rate": r} for r in syn["strain_rates"]]
    load0 = os.getloadavg()[0]
    t0, c0 = time.perf_counter(), cpu_seconds()
    ms = synthesize(
        pre.fixed,
        truth,
        tests,
        max_strain=syn["max_strain"],
        points=syn["points"],
        seeds=tuple(syn["seeds"]),
        noise=syn["noise"],
        simulate=EngineSimulator(scenario, "cpu", jobs),
        common_packings=True,
        scenario=scenario,
    )
    synth = {"wall_time_s": time.perf_counter() - t0, "cpu_time_s": cpu_seconds() - c0}
    explicit = {
        "seeds": a.seeds,
        "samples": a.samples,
        "iterations": a.iterations,
        "strategy": a.strategy,
        "refine": a.refine,
        # the data average their seeds' packings: that many specimens' worth (as the CLI is told)
        "measured_packings": a.measured_packings or float(len(syn["seeds"])),
    }
    if a.points:
        explicit["points"] = a.points
    names = tuple(x for x in a.candidates.split(",") if x) or None
    opts = diagnose_options(a.preset, scenario, {}, {}, names, explicit, (), 0)
    sim = EngineSimulator(scenario, "cpu", jobs)
    t0, c0 = time.perf_counter(), cpu_seconds()
    r = run_diagnosis(ms, opts, simulate=sim)
    wall, cpu = time.perf_counter() - t0, cpu_seconds() - c0
    out = {
        "preset": a.preset,
        "truth": truth,
        "options": opts.to_json(),
        "jobs": jobs,
        "cores": os.cpu_count(),
        "machine": platform.processor() or platform.machine(),
        "load_average_1min": [load0, os.getloadavg()[0]],
        "synthesize": synth,
        "wall_time_s": wall,
        "cpu_time_s": cpu,
        "simulations": r["simulations"],
        "simulations_run": r.get("simulations_run"),
        "particle_steps": sim.particle_steps,
        "batches": r.get("batches"),
        "cause": r["cause"],
        "parameters": r["parameters"] or r["baseline"]["parameters"],
        "intervals": r.get("intervals"),
        "heldout_gain": r["heldout_gain"],
        "packing_spread": r["packing_spread"],
        "candidates": {
            c["name"]: {
                "parameters": c["parameters"],
                "intervals": c.get("intervals"),
                "heldout_gain": c["heldout_gain"],
                "delta_bic": c["delta_bic"],
                "justified": c["justified"],
            }
            for c in r["candidates"]
        },
    }
    print(
        f"{a.preset} ({opts.strategy}): {wall:.0f} s wall, {cpu:.0f} s CPU on {jobs} process(es) "
        f"(load {load0:.1f} -> {os.getloadavg()[0]:.1f}); {r['simulations']} simulations ({r.get('simulations_run')} run), "
        f"{sim.particle_steps:.3g} particle-steps ({sim.particle_steps / max(cpu, 1e-9):.3g} per CPU second)"
    )
    for b in r.get("batches") or []:
        print(
            f"  {b['stage']}: {b['simulations']} simulations ({b.get('simulations_run')} run), {b['particle_steps']:.3g} particle-steps, {b['wall_time_s']:.0f} s"
        )
    print(f"cause {r['cause']}: {out['parameters']} intervals {out['intervals']} gain {r['heldout_gain']:.3f}")
    Path(a.out).mkdir(parents=True, exist_ok=True)
    name = f"diagnosis_{a.preset}_{opts.strategy}{'_' + a.label if a.label else ''}.json"
    from gelsweep.engine.jsonsafe import plain

    (Path(a.out) / name).write_text(json.dumps(plain(out), indent=1))
    return out


if __name__ == "__main__":
    main()
