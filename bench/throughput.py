"""Throughput of the batched DEM: particle-steps per second against batch size.

Builds W compression worlds (Table 1 parameters, one packing seed each, shear
history on), runs them through genesis until every world is loading (the phase that
holds ~95 % of a real test's steps), then times a fixed number of steps. One world
alone is the one-case-at-a-time baseline: running W cases one by one costs W times
its step time, so the batched speed-up is pss(W) / pss(1).

    python bench/throughput.py --device cuda --worlds 1,16,256,1024
"""

from __future__ import annotations

import argparse
import json
import platform
import re
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def gpu_name(device: str) -> str:
    import warp as wp

    if device == "cpu":
        return platform.processor() or platform.machine()
    return wp.get_device(device).name


def kernel_times(sim, steps: int) -> dict:
    """Per-kernel GPU time [µs per step] over ``steps`` steps launched one by one (CUDA events)."""
    import warp as wp

    wp.timing_begin(cuda_filter=wp.TIMING_KERNEL)
    for _ in range(steps):
        sim.step()
    totals: dict[str, float] = {}
    for r in wp.timing_end():
        name = re.sub(r"_[0-9a-f]{6,}$", "", r.name.removeprefix("forward kernel "))  # drop the module hash
        totals[name] = totals.get(name, 0.0) + r.elapsed * 1e3 / steps
    return dict(sorted(totals.items(), key=lambda kv: -kv[1]))


def measure(
    n_worlds: int,
    device: str,
    steps: int,
    phase: str,
    overrides: dict,
    profile: int = 0,
    skin: float | None = None,
    registers: int | None = None,
    same_packing: bool = False,
) -> dict:
    import warp as wp

    from gelsweep.engine import scenarios
    from gelsweep.engine.scenarios import Case
    from gelsweep.engine.scenarios.compression import CompressionBatch, _build

    sc = scenarios.get("compression")
    params = sc.validate(overrides)
    t0 = time.perf_counter()
    worlds = [_build(Case(str(k), params, 0 if same_packing else k)) for k in range(n_worlds)]
    if skin is not None:
        for w in worlds:
            w.spec.skin = skin * float(w.spec.radius.min())
    cb = CompressionBatch(worlds, device)
    build_s = time.perf_counter() - t0
    sim = cb.sim
    if registers:
        from gelsweep.engine.kernels import contact as kc

        assert sim.solver.contact_kernel is kc.eval_contacts_plain, (
            "--contact-registers applies to the plain contact kernel"
        )
        sim.set_contact_kernel(kc._make_eval_contacts(False, False, max_registers=registers))
    chunk = 500 if device != "cpu" else 100
    t0 = time.perf_counter()
    if phase == "load":
        warm = cb.run_genesis(200000, chunk)
    else:
        sim.steps(chunk)
        warm = chunk
    wp.synchronize_device(device)
    warm_s = time.perf_counter() - t0
    running = int(np.count_nonzero(cb.batch.state.world_status.numpy() == 0))
    n_particles = cb.batch.particle_count
    sim.steps(chunk)  # graph capture (CUDA) happens outside the timed window
    wp.synchronize_device(device)
    t0 = time.perf_counter()
    done = 0
    while done < steps:
        sim.steps(chunk)
        done += chunk
    wp.synchronize_device(device)
    dt = time.perf_counter() - t0
    running_after = int(np.count_nonzero(cb.batch.state.world_status.numpy() == 0))
    profiled = kernel_times(sim, profile) if profile and device != "cpu" else None
    return {
        "worlds": n_worlds,
        "particles_per_world": n_particles / n_worlds,
        "particles": n_particles,
        "steps": done,
        "seconds": dt,
        "steps_per_second": done / dt,
        "particle_steps_per_second": n_particles * done / dt,
        "worlds_running_before": running,
        "worlds_running_after": running_after,
        "warmup_steps": warm,
        "warmup_seconds": warm_s,
        "build_seconds": build_s,
        **({"kernel_us_per_step": profiled} if profiled else {}),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    ap.add_argument("--worlds", default="1,16,256,1024", help="comma-separated batch sizes")
    ap.add_argument("--steps", type=int, default=2000, help="timed steps per batch size")
    ap.add_argument(
        "--phase",
        default="load",
        choices=["load", "genesis"],
        help="time the loading phase (default) or the start of genesis",
    )
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="compression parameter override")
    ap.add_argument(
        "--profile",
        type=int,
        default=0,
        metavar="STEPS",
        help="CUDA: after timing, GPU time per kernel over STEPS steps launched one by one",
    )
    ap.add_argument(
        "--skin",
        type=float,
        default=None,
        metavar="FACTOR",
        help="Verlet skin as a multiple of each world's smallest radius (engine default 0.2)",
    )
    ap.add_argument(
        "--contact-registers",
        type=int,
        default=None,
        metavar="N",
        help="CUDA: cap the plain contact kernel at N registers a thread (engine default 64)",
    )
    ap.add_argument(
        "--same-packing",
        action="store_true",
        help="every world from one packing seed: a batch then differs from one world only by being batched",
    )
    ap.add_argument(
        "--ab-pairs-once",
        action="store_true",
        help="CPU: time each size with the contact kernels that compute each pair once (the default) and with the ones that compute both sides",
    )
    ap.add_argument("--json", default=None, help="output file (default bench/results/throughput_<device>.json)")
    args = ap.parse_args(argv)
    import warp as wp

    wp.config.quiet = True
    overrides = dict(s.split("=", 1) for s in args.set)
    sizes = [int(x) for x in args.worlds.split(",")]
    path = Path(args.json) if args.json else Path(__file__).parent / "results" / f"throughput_{args.device}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    out = {
        "benchmark": "throughput",
        "device": args.device,
        "device_name": gpu_name(args.device),
        "warp": wp.__version__,
        "phase": args.phase,
        "overrides": overrides,
        **({"skin_factor": args.skin} if args.skin is not None else {}),
        **({"contact_registers": args.contact_registers} if args.contact_registers else {}),
        "same_packing": args.same_packing,
        "results": [],
    }
    from gelsweep.engine.kernels import contact as kc

    rows = out["results"]
    variants = [True, False] if args.ab_pairs_once and args.device == "cpu" else [kc.PAIRS_ONCE_ON_CPU]
    for w in sizes:
        for once in variants:
            kc.PAIRS_ONCE_ON_CPU = once
            r = measure(
            w, args.device, args.steps, args.phase, overrides, args.profile, args.skin, args.contact_registers,
            args.same_packing,
        )  # fmt: skip
            if args.device == "cpu":
                r["pairs_once"] = once
            rows.append(r)
            base = next((x for x in rows if x["worlds"] == 1 and x.get("pairs_once") == r.get("pairs_once")), None)
            if base:
                r["speedup_vs_one_at_a_time"] = r["particle_steps_per_second"] / base["particle_steps_per_second"]
            label = f" [pairs once: {once}]" if args.device == "cpu" else ""
            print(
                f"{w:5d} worlds × {r['particles_per_world']:.0f} particles{label}: {r['particle_steps_per_second']:.3e} particle-steps/s"
                f"  ({r['steps_per_second']:.0f} steps/s, {r['seconds']:.2f} s timed, warm-up {r['warmup_steps']} steps in {r['warmup_seconds']:.1f} s)"
                + (f", {r['speedup_vs_one_at_a_time']:.1f}× one case at a time" if base else ""),
                flush=True,
            )
            for name, us in r.get("kernel_us_per_step", {}).items():
                print(f"      {us:8.2f} µs/step  {name}")
            path.write_text(json.dumps(out, indent=2))  # after every size, so a cut-short run keeps its figures
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
