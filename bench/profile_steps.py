"""Where a step's time goes: device time per kernel, for a compression or extrusion batch.

Builds the batch the way ``bench/throughput.py`` (compression: W worlds run through
genesis until every world is loading) or ``bench/extrusion_grid.py`` (extrusion: the
first W cases of the seed's grid, stepped until every world extrudes, then ``--skip``
steps more) does, then

- replays ``--steps`` steps the normal way (a CUDA graph on GPU) and reports the wall
  time per step;
- runs the same number of steps again launch by launch under Warp's activity timer
  (``wp.timing_begin``; on CPU each launch of one step replayed 200 times from its own
  capture), and reports each kernel's device time per step, its share,
  and its nanoseconds per particle, together with the fraction of worlds that rebuilt
  their neighbour rows per step.

The sum of kernel times against the graph's wall time per step says whether a batch
is bound by the kernels' work or by launch latency (the gaps between them).

    python bench/profile_steps.py --device cuda --scenario compression --worlds 256
    python bench/profile_steps.py --device cuda --scenario extrusion --worlds 36
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from extrusion_grid import NEEDLE_LENGTHS, NOZZLE_DIAMETERS  # noqa: E402  (the seed's grid, this folder)


def compression_batch(n_worlds: int, device: str, overrides: dict):
    from gelsweep.engine import scenarios
    from gelsweep.engine.scenarios import Case
    from gelsweep.engine.scenarios.compression import CompressionBatch, _build

    params = scenarios.get("compression").validate(overrides)
    cb = CompressionBatch([_build(Case(str(k), params, k)) for k in range(n_worlds)], device)
    cb.run_genesis(200000, 500 if device != "cpu" else 100)
    return cb.sim


def extrusion_batch(n_worlds: int, device: str, overrides: dict, skip: int):
    from gelsweep.engine import scenarios
    from gelsweep.engine.cli import expand_cli_cases
    from gelsweep.engine.scenarios.extrusion import EXTRUDE, ExtrusionBatch, _build

    sc = scenarios.get("extrusion")
    seeds = max(1, -(-n_worlds // (len(NOZZLE_DIAMETERS) * len(NEEDLE_LENGTHS))))
    cases = expand_cli_cases(
        sc, overrides, [("nozzle_diameter", list(NOZZLE_DIAMETERS)), ("needle_length", list(NEEDLE_LENGTHS))], seeds, 0
    )
    # the grid's order is seed-major within each (nozzle, needle): take a spread of geometries
    cases = sorted(cases, key=lambda c: (c.seed, c.id))[:n_worlds]
    eb = ExtrusionBatch([_build(c) for c in cases], device)
    sim = eb.sim
    chunk = 1000 if device != "cpu" else 100
    while sim.steps_taken < eb.max_steps:
        sim.steps(chunk)
        phase = eb.progress.numpy()["phase"]
        status = eb.batch.state.world_status.numpy()
        if np.all((phase == EXTRUDE) | (status != 0)):
            break
    done = 0
    while done < skip:
        sim.steps(chunk)
        done += chunk
    return sim


def cpu_kernel_times(sim, per_kernel, steps: int, replays: int = 200) -> None:
    """CPU: each launch of one step replayed ``replays`` times from its own capture, added to
    ``per_kernel`` as ``steps`` steps' worth [ms, launches].

    A CPU launch is synchronous and a capture replays it in C++ without Python's launch
    overhead, so the time of ``replays`` replays over their count is the kernel's own.
    Repeating a launch changes the state it reads (forces, rows), not the work it does.
    """
    import warp as wp

    recorded = []
    launch = wp.launch

    def record(kernel, dim, *a, **k):
        cmd = launch(kernel, dim, *a, **{**k, "record_cmd": True})
        recorded.append((getattr(kernel, "key", str(kernel)), cmd))
        return cmd

    wp.launch = record  # every module's wp.launch: the solver's and the scenario's update
    try:
        sim.step()
    finally:
        wp.launch = launch
    for name, cmd in recorded:
        with wp.ScopedCapture(device="cpu") as cap:
            for _ in range(replays):
                cmd.launch()
        wp.capture_launch(cap.graph)  # warm
        t0 = time.perf_counter()
        wp.capture_launch(cap.graph)
        per_kernel[name][0] += steps * 1e3 * (time.perf_counter() - t0) / replays
        per_kernel[name][1] += steps


def profile(sim, steps: int, device: str) -> dict:
    import warp as wp

    b = sim.b
    N = b.particle_count
    sim.steps(steps)  # graph capture (CUDA) outside the timed window
    wp.synchronize_device(device)
    t0 = time.perf_counter()
    sim.steps(steps)
    wp.synchronize_device(device)
    wall = time.perf_counter() - t0
    running = int(np.count_nonzero(b.state.world_status.numpy() == 0))

    per_kernel = collections.defaultdict(lambda: [0.0, 0])
    rebuilt = 0
    cuda = wp.get_device(device).is_cuda
    if cuda:
        wp.timing_begin(cuda_filter=wp.TIMING_KERNEL)
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.step()
        rebuilt += int(np.count_nonzero(b.state.world_rebuild.numpy()))  # after a step it holds the next step's flag
    wp.synchronize_device(device)
    eager = time.perf_counter() - t0
    if cuda:
        for r in wp.timing_end():
            name = r.name.split("(")[0].strip()
            per_kernel[name][0] += r.elapsed  # ms
            per_kernel[name][1] += 1
    if not cuda:
        cpu_kernel_times(sim, per_kernel, steps)
    total_ms = sum(v[0] for v in per_kernel.values())
    kernels = [
        {
            "kernel": k,
            "launches_per_step": v[1] / steps,
            "us_per_step": 1e3 * v[0] / steps,
            "share": v[0] / total_ms if total_ms else None,
            "ns_per_particle": 1e6 * v[0] / steps / max(N, 1),
        }
        for k, v in sorted(per_kernel.items(), key=lambda kv: -kv[1][0])
    ]
    return {
        "worlds": b.world_count,
        "particles": N,
        "worlds_running": running,
        "steps": steps,
        "graph_us_per_step": 1e6 * wall / steps,
        "graph_particle_steps_per_second": N * steps / wall,
        "eager_us_per_step": 1e6 * eager / steps,
        "kernel_us_per_step": 1e3 * total_ms / steps if total_ms else None,
        "worlds_rebuilding_per_step": rebuilt / steps / b.world_count,
        "kernels": kernels,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    ap.add_argument("--scenario", default="compression", choices=["compression", "extrusion"])
    ap.add_argument("--worlds", default="256", help="comma-separated batch sizes")
    ap.add_argument("--steps", type=int, default=500, help="profiled steps")
    ap.add_argument(
        "--skip", type=int, default=20000, help="extrusion: steps into the extrusion phase before profiling"
    )
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="scenario parameter override")
    ap.add_argument("--json", default=None, help="output file (default bench/results/profile_<scenario>_<device>.json)")
    args = ap.parse_args(argv)
    import warp as wp

    wp.config.quiet = True
    overrides = dict(s.split("=", 1) for s in args.set)
    path = (
        Path(args.json)
        if args.json
        else Path(__file__).parent / "results" / f"profile_{args.scenario}_{args.device}.json"
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    name = wp.get_device(args.device).name if args.device != "cpu" else "cpu"
    out = {
        "benchmark": "profile_steps",
        "scenario": args.scenario,
        "device": args.device,
        "device_name": name,
        "warp": wp.__version__,
        "overrides": overrides,
        "results": [],
    }
    for w in (int(x) for x in args.worlds.split(",")):
        if args.scenario == "compression":
            sim = compression_batch(w, args.device, overrides)
        else:
            sim = extrusion_batch(w, args.device, overrides, args.skip)
        r = profile(sim, args.steps, args.device)
        out["results"].append(r)
        path.write_text(json.dumps(out, indent=2))
        ks = r["kernel_us_per_step"]
        print(
            f"{args.scenario}: {w} worlds, {r['particles']} particles ({r['worlds_running']} running): graph {r['graph_us_per_step']:.1f} µs/step"
            f" = {r['graph_particle_steps_per_second']:.3e} particle-steps/s; eager {r['eager_us_per_step']:.1f} µs/step"
            + (f"; kernels {ks:.1f} µs/step" if ks else "")
            + f"; {100 * r['worlds_rebuilding_per_step']:.1f} % of worlds rebuild per step",
            flush=True,
        )
        for k in r["kernels"]:
            print(
                f"  {k['kernel']:<40} {k['us_per_step']:9.2f} µs/step {100 * k['share']:5.1f} %  {k['ns_per_particle']:7.3f} ns/particle  ×{k['launches_per_step']:.0f}"
            )
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
