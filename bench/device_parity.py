"""The same small cases on the CPU and on a GPU: does CUDA give the same physics?

A granular system is chaotic: CPU and CUDA round differently (fused multiply-adds, the
square root), so their trajectories part after some thousands of steps and only
statistics can agree, as two packings of one recipe agree. Each case here therefore
reports the metrics a user reads (modulus, stresses, strength, bonds broken, mass held at
rest), and ``--compare`` prints their relative differences against the other device's
run, to read beside the packing noise of the same metric (the spread over the two seeds
each case runs).

    python bench/device_parity.py --device cpu --json /tmp/cpu.json
    python bench/device_parity.py --device cuda --json /tmp/cuda.json
    python bench/device_parity.py --compare /tmp/cpu.json /tmp/cuda.json

Cases: the periodic cell (oedometric, biaxial; and a test loaded from a common cell packing
made by genesis only; and oedometric cells of 96 and 400 discs over eight seeds, whose means
are compared against their standard error), a bonded unconfined compression, and the
cohesive syringe ink.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "engine"))

from dem_helpers import TINY_SYRINGE  # noqa: E402  (the tests' tiny syringe, one definition)

SEEDS = (1, 2)
CELL = dict(
    particles=96,
    friction=0.5,
    confining_stress=50.0,
    max_inertial_number=1e-3,
    modulus=5e3,
    max_strain=0.03,
    strain_increment=0.003,
)
BONDED = dict(
    width=4e-3,
    height=3e-3,
    platen_speed=2e-3,
    max_strain=0.1,
    strain_increment=2e-3,
    mode="unconfined",
    bond_modulus=3.9e3,
    bond_tensile_strength=100.0,
    bond_shear_strength=100.0,
)
SYRINGE = TINY_SYRINGE  # the tests' CPU-sized syringe
# the metrics printed first; every other numeric metric follows
METRICS = {
    "periodic": ("modulus_Pa", "peak_stress_Pa"),
    "compression": ("failure_stress_Pa", "failure_strain", "bonds_broken", "modulus_Pa"),
    "extrusion": ("extruded_fraction_at_rest", "mass_balance_error"),
}
SKIP = ("time", "seconds", "steps_per", "particle_steps")


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def run_cases(device: str) -> dict:
    from gelsweep.engine import scenarios
    from gelsweep.engine.scenarios import Case
    from gelsweep.engine.scenarios.periodic import make_cell_packings

    per = scenarios.get("periodic")
    jobs = {
        "cell_oedometric": (
            "periodic",
            [Case(f"s{s}", per.validate({**CELL, "loading": "oedometric"}), s) for s in SEEDS],
        ),
        "cell_biaxial": ("periodic", [Case(f"s{s}", per.validate({**CELL, "loading": "biaxial"}), s) for s in SEEDS]),
        "compression_bonded": (
            "compression",
            [Case(f"s{s}", scenarios.get("compression").validate(BONDED), s) for s in SEEDS],
        ),
        "extrusion_ink": ("extrusion", [Case(f"s{s}", scenarios.get("extrusion").validate(SYRINGE), s) for s in SEEDS]),
    }
    out: dict = {}
    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        cells = make_cell_packings([Case(f"s{s}", per.validate(CELL), s) for s in SEEDS], device, d)
        made = time.perf_counter() - t
        jobs["cell_from_packing"] = (
            "periodic",
            [Case(f"s{s}", per.validate({**CELL, "packing": p}), s) for s, p in zip(SEEDS, cells)],
        )
        for n in (96, 400):
            # eight seeds: a packing's own spread, so a device difference can be read against it
            cases = [Case(f"s{s}", per.validate({**CELL, "particles": n, "max_strain": 0.01}), s) for s in range(1, 9)]
            jobs[f"cell_oedometric_{n}_8_seeds"] = ("periodic", cases)
        for name, (scenario, cases) in jobs.items():
            t = time.perf_counter()
            results = scenarios.get(scenario).run(cases, device=device)
            row = {"seconds": time.perf_counter() - t, "status": [r.status for r in results]}
            if name == "cell_from_packing":
                row["genesis_seconds"] = made
            names = METRICS[scenario] + tuple(
                sorted(
                    k
                    for k, v in results[0].metrics.items()
                    if k not in METRICS[scenario] and _number(v) and not any(x in k for x in SKIP)
                )
            )
            for m in names:
                row[m] = [r.metrics.get(m) for r in results]
            out[name] = row
            print(f"{name}: {row}", flush=True)
    return out


def compare(a_path: str, b_path: str) -> None:
    a, b = json.loads(Path(a_path).read_text()), json.loads(Path(b_path).read_text())
    print(f"{a['device']} ({a['device_name']}) against {b['device']} ({b['device_name']})")
    for name, ra in a["cases"].items():
        rb = b["cases"].get(name)
        if rb is None:
            continue
        for m, va in ra.items():
            if m in ("seconds", "genesis_seconds", "status"):
                continue
            vb = rb.get(m)
            line = []
            for x, y in zip(va, vb or []):
                if isinstance(x, (int, float)) and isinstance(y, (int, float)) and x:
                    line.append(f"{x:.4g} / {y:.4g} ({(y - x) / abs(x):+.1%})")
                else:
                    line.append(f"{x} / {y}")
            seeds = ""
            if len(va) == 2 and all(isinstance(x, (int, float)) for x in va) and va[0]:
                seeds = f"; seed spread on {a['device']} {(va[1] - va[0]) / abs(va[0]):+.1%}"
            if len(va) > 2:
                xa, xb = np.asarray(va, float), np.asarray(vb, float)
                se = np.hypot(xa.std(ddof=1), xb.std(ddof=1)) / np.sqrt(len(xa))
                line = [f"mean {xa.mean():.4g} / {xb.mean():.4g} ({(xb.mean() - xa.mean()) / abs(xa.mean()):+.1%})"]
                seeds = f"; standard error of the difference {se / abs(xa.mean()):.1%}"
            print(f"  {name} {m}: " + ", ".join(line) + seeds)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--json", default=None, help="output file")
    ap.add_argument("--compare", nargs=2, metavar=("A.json", "B.json"), default=None)
    args = ap.parse_args(argv)
    if args.compare:
        compare(*args.compare)
        return 0
    import warp as wp

    wp.config.quiet = True
    dev = wp.get_device(args.device)
    result = {
        "benchmark": "device_parity",
        "device": args.device,
        "device_name": dev.name if dev.is_cuda else (platform.processor() or platform.machine()),
        "warp": wp.__version__,
        "cases": run_cases(args.device),
    }
    path = Path(args.json or f"bench/results/device_parity_{args.device}.json")
    path.write_text(json.dumps(result, indent=1))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
