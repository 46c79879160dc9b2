"""Flow curve of the extrusion scenario's ink: piston pressure against flow rate, Herschel-Bulkley fit.

One syringe (the scenario's defaults unless ``--set``) is pushed at several piston
speeds, each with several packing seeds, as ONE batch: the same cases as

    gelsweep run extrusion --sweep piston_speed=2e-3,4e-3,... --seeds N

For each case: the steady-window mean piston pressure P [Pa] (``piston_pressure_mean_Pa``),
the flow rate the piston imposes Q = B t v [m³/s] and the measured one (extruded mass
rate over ρ φ: their ratio is the continuity check), the extruded fraction at rest and
the ink regime. The fit is P = P_y + K Q^n on every case whose push ran its course (not
blocked or cut short by max_piston_pressure; engine/rheology.py), with covariance
intervals and a bootstrap over the seeds.

    python bench/extrusion_flow_curve.py --set radius=20e-6 --speeds 2,4,8,16,32 --seeds 3

Speeds are in mm/s. Writes bench/results/extrusion_flow_curve_<device>.json.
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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    ap.add_argument("--speeds", default="2,4,8,16,32", help="piston speeds [mm/s], comma-separated")
    ap.add_argument("--seeds", type=int, default=3, help="packing seeds per speed")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="extrusion parameter override")
    ap.add_argument(
        "--out", default=None, help="output file (default bench/results/extrusion_flow_curve_<device>.json)"
    )
    args = ap.parse_args(argv)
    import numpy as np
    import warp as wp

    from gelsweep.engine import scenarios
    from gelsweep.engine.cli import expand_cli_cases
    from gelsweep.engine.params import ParamError
    from gelsweep.engine.rheology import bootstrap_herschel_bulkley, fit_herschel_bulkley

    wp.config.quiet = True
    overrides = dict(s.split("=", 1) for s in args.set)
    speeds = [f"{float(v) * 1e-3:g}" for v in args.speeds.split(",")]
    sc = scenarios.get("extrusion")
    try:
        cases = expand_cli_cases(sc, overrides, [("piston_speed", speeds)], args.seeds)
    except ParamError as e:
        print(f"error: parameter {e.field}: {e.reason}", file=sys.stderr)
        return 2
    t0, c0 = time.perf_counter(), time.process_time()
    results = sc.run(cases, device=args.device)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    rows = []
    for r in results:
        m = r.metrics
        row = {"id": r.id, "seed": r.seed, "piston_speed_m_per_s": r.params["piston_speed"], "status": r.status}
        if r.status == "done":
            for k in (
                "piston_flow_rate_m3_per_s",
                "flow_rate_m3_per_s",
                "piston_pressure_mean_Pa",
                "extruded_fraction_at_rest",
                "dripped_fraction_at_rest",
                "creep_fraction_per_fall",
                "mass_balance_error",
                "rest_mass_balance_error",
                "ink_regime",
                "ink_message",
                "gravity_drained",
                "piston_contact_fraction",
                "particle_count",
                "steps",
            ):
                row[k] = m.get(k)
        else:
            row["error"] = r.error
        rows.append(row)
    # every push that ran its course is a point of the curve; an ink that lost a few grains
    # at rest (drains_at_rest, flagged in its row) still flowed under the piston
    good = [x for x in rows if x["status"] == "done" and x["ink_regime"] in ("extrudes", "drains_at_rest")]
    q = np.array([x["piston_flow_rate_m3_per_s"] for x in good], float)
    p = np.array([x["piston_pressure_mean_Pa"] for x in good], float)
    out = {
        "benchmark": "extrusion_flow_curve",
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "device": args.device,
        "warp": wp.__version__,
        "python": platform.python_version(),
        "overrides": overrides,
        "speeds_m_per_s": [float(v) for v in speeds],
        "seeds": args.seeds,
        "params": {k: v for k, v in cases[0].params.items() if k != "piston_speed"},
        "wall_seconds": wall,
        "process_cpu_seconds": cpu,
        "cases": rows,
    }
    try:
        out["fit"] = fit_herschel_bulkley(q, p)
        curves = []
        for s in sorted({x["seed"] for x in good}):
            pts = [x for x in good if x["seed"] == s]
            curves.append(([x["piston_flow_rate_m3_per_s"] for x in pts], [x["piston_pressure_mean_Pa"] for x in pts]))
        if len(curves) >= 2:
            out["bootstrap_over_seeds"] = bootstrap_herschel_bulkley(curves)
    except (ValueError, RuntimeError) as e:
        out["fit_error"] = str(e)
    path = (
        Path(args.out) if args.out else Path(__file__).parent / "results" / f"extrusion_flow_curve_{args.device}.json"
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2, default=str))
    print(f"{len(cases)} cases in {wall:.0f} s wall ({cpu:.0f} s CPU of this process)")
    print(
        "| v (mm/s) | seed | Q piston (m³/s) | Q measured / piston | P (Pa) | below the tip at rest (%) | dripped (%) | regime |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for x in rows:
        if x["status"] != "done":
            print(f"| {x['piston_speed_m_per_s'] * 1e3:g} | {x['seed']} | failed: {x['error']} |")
            continue
        ratio = x["flow_rate_m3_per_s"] / x["piston_flow_rate_m3_per_s"]
        print(
            f"| {x['piston_speed_m_per_s'] * 1e3:g} | {x['seed']} | {x['piston_flow_rate_m3_per_s']:.3g} | {ratio:.3g} | "
            f"{x['piston_pressure_mean_Pa']:.4g} | {100 * x['extruded_fraction_at_rest']:.3g} | "
            f"{100 * x['dripped_fraction_at_rest']:.3g} | {x['ink_regime']} |"
        )
    if "fit" in out:
        f = out["fit"]
        print(
            f"HB fit on {f['points']} points: P_y = {f['yield_pressure_Pa']:.4g} Pa [{f['yield_pressure_lo_Pa']:.4g}, {f['yield_pressure_hi_Pa']:.4g}], "
            f"K = {f['consistency']:.4g} {f['consistency_unit']} [{f['consistency_lo']:.4g}, {f['consistency_hi']:.4g}], "
            f"n = {f['flow_index']:.3g} [{f['flow_index_lo']:.3g}, {f['flow_index_hi']:.3g}], rmse {f['rmse_Pa']:.3g} Pa"
        )
        if "bootstrap_over_seeds" in out:
            b = out["bootstrap_over_seeds"]
            print(
                f"bootstrap over seeds ({b['resamples']} resamples): P_y [{b['yield_pressure_Pa_lo']:.4g}, {b['yield_pressure_Pa_hi']:.4g}] Pa, "
                f"K [{b['consistency_lo']:.4g}, {b['consistency_hi']:.4g}], n [{b['flow_index_lo']:.3g}, {b['flow_index_hi']:.3g}]"
            )
    else:
        print(f"no fit: {out.get('fit_error')}")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
