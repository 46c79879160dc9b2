"""Before/after check of a behaviour-preserving change: a sha256 of each small CPU case's results.

Runs a fixed set of small cases through the scenario registry (``Scenario.run``, as the CLI
and the service do) on the CPU and hashes, per case, its status, error, series (the curves)
and metrics less the wall-clock ones (``wall_time_s``, ``batch_wall_time_s``). Cases that
share a batch run together, so the per-world layout (global wall indices, mixed modes in one
batch) is covered too. Each batch takes seconds to a minute on one core.

    python bench/behaviour_hashes.py --out before.json    # on the unchanged tree
    python bench/behaviour_hashes.py --check before.json  # after: exit 1 if any hash differs

Compare on one machine (the CPU kernels are compiled for it). bench/results/
behaviour_hashes_cpu.json holds the hashes of the tree after issue #29's Model/State/Control split and
the extrusion's slow outlet release, drip criterion and 150 Pa ink (issue #33: only the extrusion cases
changed then).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "engine"))

from dem_helpers import TINY_SYRINGE  # noqa: E402  (the tests' tiny syringe, one definition)
from device_parity import BONDED  # noqa: E402  (its bonded unconfined specimen, the tests' tiny box)

TIMING_KEYS = {"wall_time_s", "batch_wall_time_s"}

# the tests' CPU-sized specimens (tests/engine/test_compression.py, test_repose.py)
BOX = dict(width=5e-3, height=2.5e-3, platen_speed=2e-3, max_strain=0.03, strain_increment=2e-3)
TINY_BOX = dict(width=4e-3, height=3e-3, platen_speed=2e-3, max_strain=0.03, strain_increment=2e-3)
SHEAR = dict(loading="shear", max_strain=0.1, strain_increment=5e-3, friction=0.5, wall_friction=0.1)
REPOSE = dict(column_width=3e-3, column_height=3e-3, floor_width=20e-3, max_time=0.3)

# batches: (label, scenario, [(case id, parameters, seed), ...])
BATCHES = [
    (
        "compression-mixed",
        "compression",
        [
            ("confined", BOX, 1),
            ("shear-platen-friction", dict(TINY_BOX, platen_friction=0.1, **SHEAR), 1),
            (
                "trim-inertial",
                dict(TINY_BOX, trim=4e-4, platen_speed=2e-4, max_inertial_number=1e-3, cor=0.3, friction=0.2),
                2,
            ),
            ("unconfined", dict(TINY_BOX, mode="unconfined", friction=0.0, timestep_factor=0.5), 3),
        ],
    ),
    ("compression-bonded", "compression", [("bonded", BONDED, 1)]),
    ("extrusion", "extrusion", [("syringe-1", TINY_SYRINGE, 1), ("syringe-2", dict(TINY_SYRINGE, adhesion=0.0), 2)]),
    ("repose", "repose", [("rough", REPOSE, 1), ("smooth", dict(REPOSE, friction=0.05, wall_friction=0.05), 2)]),
    # still after its 5 fall times, before max_time (the heaps above run to max_time)
    ("repose-still", "repose", [("still", dict(REPOSE, still_speed=5.0), 3)]),
    ("collision", "collision", [("cor-0.5", {}, 0), ("cor-0.1", {"cor": 0.1}, 0)]),
]


def digest(result) -> str:
    metrics = {k: v for k, v in result.metrics.items() if k not in TIMING_KEYS}
    body = {"status": result.status, "error": result.error, "metrics": metrics, "series": result.series}
    return hashlib.sha256(json.dumps(body, sort_keys=True, allow_nan=True).encode()).hexdigest()


def packing_batch(folder: Path):
    """A compression case started from a packing CSV that ``make_packings`` (genesis only) wrote."""
    from gelsweep.engine import scenarios
    from gelsweep.engine.scenarios import Case
    from gelsweep.engine.scenarios.compression import make_packings

    sc = scenarios.get("compression")
    made = dict(TINY_BOX, mode="unconfined", friction=0.0, timestep_factor=0.5)
    (path,) = make_packings([Case("genesis", sc.validate(made), 4)], "cpu", folder)
    text = Path(path).read_bytes()
    yield "packing-csv", hashlib.sha256(text).hexdigest()
    (r,) = sc.run([Case("from-packing", sc.validate(dict(made, packing=path)), 4)], device="cpu")
    yield "from-packing", digest(r)


def run_all(only: set[str] | None = None) -> dict[str, str]:
    import warp as wp

    wp.config.quiet = True
    from gelsweep.engine import scenarios
    from gelsweep.engine.scenarios import Case

    out: dict[str, str] = {}
    for label, name, cases in BATCHES:
        if only and label not in only:
            continue
        sc = scenarios.get(name)
        t0 = time.perf_counter()
        results = sc.run([Case(cid, sc.validate(p), seed) for cid, p, seed in cases], device="cpu")
        for r in results:
            out[f"{label}/{r.id}"] = h = digest(r)
            print(f"{label}/{r.id:24s} {r.status:7s} {h}", flush=True)
        print(f"  ({time.perf_counter() - t0:.1f} s)", flush=True)
    if not only or "compression-packing" in only:
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory() as tmp:
            for key, h in packing_batch(Path(tmp)):
                out[f"compression-packing/{key}"] = h
                print(f"compression-packing/{key:18s} {h}", flush=True)
        print(f"  ({time.perf_counter() - t0:.1f} s)", flush=True)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", help="write the hashes to this JSON file")
    ap.add_argument("--check", help="compare with the hashes in this JSON file; exit 1 if any differs")
    ap.add_argument("--only", action="append", help="batch label to run (repeatable; default all)")
    args = ap.parse_args(argv)
    hashes = run_all(set(args.only) if args.only else None)
    if args.out:
        Path(args.out).write_text(json.dumps(hashes, indent=2, sort_keys=True) + "\n")
    if args.check:
        ref = json.loads(Path(args.check).read_text())
        bad = [k for k in hashes if ref.get(k) != hashes[k]]
        for k in bad:
            print(f"DIFFERS: {k}: {ref.get(k)} -> {hashes[k]}")
        print(f"{len(hashes) - len(bad)}/{len(hashes)} hashes identical")
        return 1 if bad else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
