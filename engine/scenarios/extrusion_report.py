"""Report of an extrusion sweep: force tables with spread over seeds, the seed comparison, plots.

Cases that differ only in their packing seed form one *group*; each group's metric is
reported as mean ± sample standard deviation over its seeds (std needs two or more).
A difference between two groups is called *resolved* when it exceeds twice its
standard error, sqrt(s₁²/n₁ + s₂²/n₂): smaller ones are packing noise.

Written files: ``force_table.csv`` / ``.md`` (mean contact force per region, and the
percentage difference against the shortest needle's entry for each diameter, seed
Tables 5-12), ``seed_comparison.md`` (beside SPEC §8's reference table),
``contour_<case>.png`` and ``force_position_<case>.png`` per group, ``summary.png``
(the grid) and ``extrusion_time.png`` (piston force and extruded mass versus time).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from ..geometry import REGIONS, Syringe

__all__ = ["SEED_TABLE", "group_results", "force_rows", "percentage_rows", "write_report"]

SEED_TABLE = {
    # (d [µm], L [mm]): (entry, center, exit, substrate) mean contact force [N], seed Tables 5, 7, 9, 11
    (200, 0.25): (0.01344, 0.00169, 0.00249, 0.00688),
    (200, 0.5): (0.01072, 0.002241, 0.00026, 0.00264),
    (200, 1.0): (0.00977, 0.00147, 0.00054, 0.00167),
    (300, 0.25): (0.01106, 0.00209, 0.00386, 0.00176),
    (300, 0.5): (0.00310, 0.00223, 0.00116, 0.00539),
    (300, 1.0): (0.00764, 0.00114, 0.00063, 0.00129),
    (400, 0.25): (0.00125, 0.00041, 0.00249, 0.00140),
    (400, 0.5): (0.00310, 0.00200, 0.00120, 0.00406),
    (400, 1.0): (0.00596, 0.00111, 0.00116, 0.00189),
    (500, 0.25): (0.00830, 0.0021, 0.00197, 0.00127),
    (500, 0.5): (0.01037, 0.00196, 0.00134, 0.0024),
    (500, 1.0): (0.00323, 0.00217, 0.00117, 0.00217),
}

FORCE_METRICS = tuple(f"{r}_force_N" for r in REGIONS)
MU_METRICS = tuple(f"{r}_mu_c" for r in REGIONS)
OTHER_METRICS = (
    "piston_force_mean_N",
    "piston_contact_fraction",
    "gravity_drained",
    "extrusion_rate_kg_per_s",
    "continuity_rate_kg_per_s",
    "extruded_mass_kg",
    "lost_mass_kg",
    "packing_fraction",
    "extruded_fraction_at_rest",
    "dripped_fraction_at_rest",
    "ink_holds_at_rest",
    "ink_blocked",
    "piston_pressure_limited",
    "piston_pressure_mean_Pa",
    "mass_balance_error",
)


def _key(r, swept):
    return tuple(r.params[n] for n in swept)


def group_results(results, swept: list[str]) -> list[dict]:
    """Groups of done results with equal swept parameters, in first-seen order.

    Each group: ``params`` (of its first case), ``key``, ``results`` and ``stats``:
    metric → (mean, std, n) over the seeds with a finite value.
    """
    groups: dict[tuple, dict] = {}
    for r in results:
        if r.status != "done":
            continue
        g = groups.setdefault(_key(r, swept), {"key": _key(r, swept), "params": r.params, "results": []})
        g["results"].append(r)
    for g in groups.values():
        stats = {}
        for m in FORCE_METRICS + MU_METRICS + OTHER_METRICS:
            v = np.array([_number(x.metrics.get(m)) for x in g["results"]], dtype=float)  # booleans count as 0/1
            v = v[np.isfinite(v)]
            stats[m] = (
                float(v.mean()) if len(v) else math.nan,
                float(v.std(ddof=1)) if len(v) > 1 else math.nan,
                int(len(v)),
            )
        g["stats"] = stats
        g["label"] = _case_label(g["params"], swept)
    return list(groups.values())


def _number(v) -> float:
    """A metric as a float: booleans as 0/1, a missing or not-applicable (None) one as NaN."""
    return math.nan if v is None else float(v)


def _case_label(p, swept):
    parts = []
    for n in swept or ("nozzle_diameter", "needle_length"):
        v = p[n]
        if n == "nozzle_diameter":
            parts.append(f"d{v * 1e6:.0f}um")
        elif n == "needle_length":
            parts.append(f"L{v * 1e3:g}mm")
        else:
            parts.append(f"{n}{v:g}" if isinstance(v, float) else f"{n}{v}")
    return "_".join(parts).replace(".", "p")


def _fmt(mean, std, scale=1.0, digits=3):
    if not math.isfinite(mean):
        return "–"
    if math.isfinite(std):
        return f"{mean * scale:.{digits}g} ± {std * scale:.2g}"
    return f"{mean * scale:.{digits}g}"


def force_rows(groups) -> list[dict]:
    """One row per group: d [µm], L [mm], seeds, then mean and std of each region's force [N]."""
    rows = []
    for g in groups:
        p = g["params"]
        row = {
            "nozzle_diameter_um": p["nozzle_diameter"] * 1e6,
            "needle_length_mm": p["needle_length"] * 1e3,
            "seeds": len(g["results"]),
        }
        for r, m in zip(REGIONS, FORCE_METRICS):
            row[f"{r}_N"], row[f"{r}_std_N"], _ = g["stats"][m]
        for r, m in zip(REGIONS, MU_METRICS):
            row[f"{r}_mu_c"], row[f"{r}_mu_c_std"], _ = g["stats"][m]
        row["piston_force_N"], row["piston_force_std_N"], _ = g["stats"]["piston_force_mean_N"]
        rows.append(row)
    return rows


def percentage_rows(groups) -> list[dict]:
    """Percentage difference 100·(F - F_ref)/F_ref, F_ref the entry force of the shortest needle of the same diameter.

    The spread is propagated to first order from both relative standard deviations
    (the reference cell itself has none: it is 0 by definition).
    """
    by_d: dict[float, list] = {}
    for g in groups:
        by_d.setdefault(round(g["params"]["nozzle_diameter"], 12), []).append(g)
    rows = []
    for d in sorted(by_d):
        gs = sorted(by_d[d], key=lambda g: g["params"]["needle_length"])
        ref, ref_s, _ = gs[0]["stats"]["entry_force_N"]
        for g in gs:
            row = {"nozzle_diameter_um": d * 1e6, "needle_length_mm": g["params"]["needle_length"] * 1e3}
            for r, m in zip(REGIONS, FORCE_METRICS):
                f, s, _ = g["stats"][m]
                pct = 100.0 * (f - ref) / ref if ref and math.isfinite(ref) else math.nan
                if g is gs[0] and r == "entry":
                    sd = 0.0
                else:
                    rel = [(s / f) if f else math.nan, (ref_s / ref) if ref else math.nan]
                    sd = (
                        100.0 * abs(f / ref) * math.sqrt(sum(x * x for x in rel if math.isfinite(x)))
                        if ref and all(math.isfinite(x) for x in rel)
                        else math.nan
                    )
                row[f"{r}_pct"], row[f"{r}_pct_std"] = pct, sd
            rows.append(row)
    return rows


def _seed_pct(d_um):
    rows = sorted((k, v) for k, v in SEED_TABLE.items() if k[0] == d_um)
    if not rows:
        return {}
    ref = rows[0][1][0]
    return {k[1]: tuple(100.0 * (v - ref) / ref for v in vals) for k, vals in rows}


def _resolved(a, b) -> str:
    (m1, s1, n1), (m2, s2, n2) = a, b
    if not (n1 > 1 and n2 > 1 and all(math.isfinite(x) for x in (m1, m2, s1, s2))):
        return "n/a"
    se = math.sqrt(s1 * s1 / n1 + s2 * s2 / n2)
    return "yes" if abs(m1 - m2) > 2.0 * se else "no"


def write_tables(groups, out: Path) -> list[Path]:
    rows = force_rows(groups)
    pct = percentage_rows(groups)
    p_csv = out / "force_table.csv"
    with p_csv.open("w", newline="") as f:
        if rows:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    p_pct = out / "force_percentages.csv"
    with p_pct.open("w", newline="") as f:
        if pct:
            w = csv.DictWriter(f, fieldnames=list(pct[0]))
            w.writeheader()
            w.writerows(pct)
    md = [
        "# Mean contact force per region (N)",
        "",
        "Mean ± std over packing seeds, steady window (the last `steady_fraction` of the piston travel).",
        "",
    ]
    md.append("| d (µm) | L (mm) | seeds | entry | center | exit | substrate | piston (N) |")
    md.append("|---|---|---|---|---|---|---|---|")
    for row, g in zip(rows, groups):
        s = g["stats"]
        md.append(
            f"| {row['nozzle_diameter_um']:.0f} | {row['needle_length_mm']:g} | {row['seeds']} | "
            + " | ".join(_fmt(*s[m][:2]) for m in FORCE_METRICS)
            + f" | {_fmt(*s['piston_force_mean_N'][:2])} |"
        )
    md += [
        "",
        "## Force-chain component ratio μ_c (seed eq 5.1)",
        "",
        "μ_c > 0: chains lean to the vertical (y), μ_c < 0: to the horizontal.",
        "",
    ]
    md.append("| d (µm) | L (mm) | entry | center | exit | substrate |")
    md.append("|---|---|---|---|---|---|")
    for row, g in zip(rows, groups):
        md.append(
            f"| {row['nozzle_diameter_um']:.0f} | {row['needle_length_mm']:g} | "
            + " | ".join(_fmt(*g["stats"][m][:2], digits=2) for m in MU_METRICS)
            + " |"
        )
    md += ["", "## Percentage difference against the shortest needle's entry force (seed Tables 6, 8, 10, 12)", ""]
    md.append("| d (µm) | L (mm) | entry % | center % | exit % | substrate % |")
    md.append("|---|---|---|---|---|---|")
    for row in pct:
        md.append(
            f"| {row['nozzle_diameter_um']:.0f} | {row['needle_length_mm']:g} | "
            + " | ".join(_fmt(row[f"{r}_pct"], row[f"{r}_pct_std"], digits=3) for r in REGIONS)
            + " |"
        )
    md += [
        "",
        "## Which differences exceed packing noise",
        "",
        "Entry force between needle lengths of one diameter; resolved = |Δ| > 2·sqrt(s₁²/n₁ + s₂²/n₂).",
        "",
    ]
    md.append("| d (µm) | L₁ → L₂ (mm) | Δ entry (N) | resolved |")
    md.append("|---|---|---|---|")
    by_d: dict[float, list] = {}
    for g in groups:
        by_d.setdefault(round(g["params"]["nozzle_diameter"], 12), []).append(g)
    for d in sorted(by_d):
        gs = sorted(by_d[d], key=lambda g: g["params"]["needle_length"])
        for a, b in zip(gs, gs[1:]):
            sa, sb = a["stats"]["entry_force_N"], b["stats"]["entry_force_N"]
            md.append(
                f"| {d * 1e6:.0f} | {a['params']['needle_length'] * 1e3:g} → {b['params']['needle_length'] * 1e3:g} | {sb[0] - sa[0]:.3g} | {_resolved(sa, sb)} |"
            )
    p_md = out / "force_table.md"
    p_md.write_text("\n".join(md) + "\n")
    return [p_csv, p_pct, p_md]


def _values(groups, name, fmt) -> str:
    """The distinct values of one parameter over the groups, formatted, in first-seen order."""
    seen = []
    for g in groups:
        v = fmt(g["params"][name])
        if v not in seen:
            seen.append(v)
    return ", ".join(seen) or "–"


def _model_text(groups) -> str:
    """The runs' own particle radius, stiffness law and cohesion, as they were set."""

    def cohesion(p):
        on = [n for n in ("capillary", "vdw") if p.get(n)]
        if p.get("adhesion"):
            on.append(f"adhesion {p['adhesion']:g} Pa")
        return " + ".join(on) if on else "none"

    radius = _values(groups, "radius", lambda r: f"{r * 1e6:.3g}")
    coh = ", ".join(dict.fromkeys(cohesion(g["params"]) for g in groups)) or "–"
    return f"{_values(groups, 'stiffness_law', str)} stiffness law, r = {radius} µm, cohesion: {coh}"


def write_seed_comparison(groups, out: Path) -> Path:
    md = [
        "# Comparison with the seed (SPEC §8 reference table, PFC2D, one run each)",
        "",
        "Ours: mean ± std over packing seeds, steady window. Ratio = ours / seed. The seed's",
        "values are single runs; several are not monotonic in L. These runs: "
        + _model_text(groups)
        + " (the seed: PFC2D, r = 10 µm, its own contact law).",
        "",
        "| d (µm) | L (mm) | region | seed (N) | ours (N) | ratio | ours % vs entry(L_min) | seed % vs entry(L_min) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    pct = {(round(r["nozzle_diameter_um"]), round(r["needle_length_mm"], 6)): r for r in percentage_rows(groups)}
    matched = 0
    for g in groups:
        p = g["params"]
        d_um, L_mm = round(p["nozzle_diameter"] * 1e6), round(p["needle_length"] * 1e3, 6)
        ref = SEED_TABLE.get((d_um, L_mm))
        if ref is None:
            continue
        matched += 1
        seed_pct = _seed_pct(d_um).get(L_mm, (math.nan,) * 4)
        ours_pct = pct.get((d_um, L_mm), {})
        for k, (r, m) in enumerate(zip(REGIONS, FORCE_METRICS)):
            mean, std, _ = g["stats"][m]
            ratio = mean / ref[k] if math.isfinite(mean) else math.nan
            op = ours_pct.get(f"{r}_pct", math.nan)
            md.append(
                f"| {d_um} | {L_mm:g} | {r} | {ref[k]:.4g} | {_fmt(mean, std)} | {ratio:.3g} | {op:.3g} | {seed_pct[k]:.3g} |"
            )
    if not matched:
        md.append("| – | – | – | – | no case matches a seed geometry | – | – | – |")
    md += [
        "",
        "## Flow regime",
        "",
        "Who drives the flow: the piston (it carries load in most steady samples) or gravity (the",
        "fill drains through the needle faster than the piston sweeps, ρ·t·φ·B·v, so the piston",
        "loses the material). Forces of a gravity-drained case are not extrusion forces.",
        "",
        "| case | piston in contact (fraction of steady samples) | extrusion rate / piston continuity rate | seeds drained by gravity |",
        "|---|---|---|---|",
    ]
    for g in groups:
        s = g["stats"]
        rate, cont = s["extrusion_rate_kg_per_s"][0], s["continuity_rate_kg_per_s"][0]
        ratio = rate / cont if cont and math.isfinite(rate) else math.nan
        drained = s["gravity_drained"]
        n_drained = f"{drained[0] * drained[2]:.0f} of {drained[2]}" if drained[2] else "–"
        md.append(f"| {g['label']} | {_fmt(*s['piston_contact_fraction'][:2], digits=2)} | {ratio:.3g} | {n_drained} |")
    md += [
        "",
        "## The ink: holds at rest, flows under the piston",
        "",
        "With the outlet lowered over `release_falls` and removed, then the piston still for `rest_falls`",
        "fall times of the syringe height: the fraction of the ink below the tip (extruded) and the part",
        "of it that left the plug (dripped: falling or nearer the substrate than the tip; holds: below",
        "1 %), the steady piston pressure, and the cases whose ink drained at rest or did not flow",
        "within `max_piston_pressure` (their forces are not extrusion forces).",
        "",
        "| case | extruded at rest (%) | dripped at rest (%) | piston pressure (Pa) | seeds holding at rest | seeds blocked | worst mass balance error |",
        "|---|---|---|---|---|---|---|",
    ]
    for g in groups:
        s = g["stats"]
        hold, blocked = s["ink_holds_at_rest"], s["ink_blocked"]
        frac = s["extruded_fraction_at_rest"]
        drip = s["dripped_fraction_at_rest"]
        worst = max((float(r.metrics.get("mass_balance_error", math.nan)) for r in g["results"]), default=math.nan)
        md.append(
            f"| {g['label']} | {_fmt(100 * frac[0], 100 * frac[1], digits=2)} | {_fmt(100 * drip[0], 100 * drip[1], digits=2)} | "
            f"{_fmt(*s['piston_pressure_mean_Pa'][:2])} | "
            + (f"{hold[0] * hold[2]:.0f} of {hold[2]}" if hold[2] else "–")
            + f" | {blocked[0] * blocked[2]:.0f} of {blocked[2]} | {worst:.2g} |"
        )
    notes = [
        f"- {r.id} ({g['label']}, seed {r.seed}): {r.metrics['ink_message']}"
        for g in groups
        for r in g["results"]
        if r.metrics.get("ink_regime") not in (None, "extrudes")
    ]
    if notes:
        md += ["", "Cases not extruding normally:", ""] + notes
    # orderings: does entry > center, exit hold per case (the seed's main qualitative claim)?
    seed_top = sum(v[0] > max(v[1], v[2]) for v in SEED_TABLE.values())
    md += ["", "## Qualitative checks", ""]
    for g in groups:
        s = g["stats"]
        e, c, x = (s[m][0] for m in FORCE_METRICS[:3])
        if all(math.isfinite(v) for v in (e, c, x)):
            md.append(
                f"- {g['label']}: entry {'>' if e > max(c, x) else '≤'} max(center, exit) (seed: entry largest in {seed_top} of {len(SEED_TABLE)} cases)"
            )
    p = out / "seed_comparison.md"
    p.write_text("\n".join(md) + "\n")
    return p


def _field(r):
    f = r.series.get("force_field")
    if not f:
        return None
    nx, ny = int(r.metrics["field_nx"]), int(r.metrics["field_ny"])
    X = np.array(f["x_m"], float).reshape(ny, nx)
    Y = np.array(f["y_m"], float).reshape(ny, nx)
    F = np.array(f["mean_force_N"], float).reshape(ny, nx)
    C = np.array(f["contacts_per_sample"], float).reshape(ny, nx)
    return X, Y, F, C


def _mean_field(g):
    """Contact-weighted mean of the seeds' fields (all seeds share the geometry)."""
    fs = [_field(r) for r in g["results"]]
    fs = [f for f in fs if f is not None]
    if not fs:
        return None
    X, Y = fs[0][0], fs[0][1]
    tot = sum(np.nan_to_num(f[2]) * f[3] for f in fs)
    cnt = sum(f[3] for f in fs)
    with np.errstate(invalid="ignore", divide="ignore"):
        return X, Y, np.where(cnt > 0, tot / np.where(cnt > 0, cnt, 1), np.nan)


def _outline(ax, p, scale=1e3):
    sy = Syringe.from_params(p)
    for k, (x0, y0, x1, y1) in enumerate(sy.walls()):
        if k in (sy.wall_index("outlet"), sy.wall_index("piston")):
            continue
        ax.plot([x0 * scale, x1 * scale], [y0 * scale, y1 * scale], color="k", lw=1.0)
    for (x0, y0, x1, y1), name in zip(sy.regions(), REGIONS):
        ax.add_patch(
            __import__("matplotlib.patches", fromlist=["Rectangle"]).Rectangle(
                (x0 * scale, y0 * scale), (x1 - x0) * scale, (y1 - y0) * scale, fill=False, ls="--", lw=0.8, color="C3"
            )
        )
        ax.text(x1 * scale, y1 * scale, name, fontsize=6, color="C3", va="bottom")
    return sy


def write_plots(groups, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    for g in groups:
        mf = _mean_field(g)
        if mf is None:
            continue
        X, Y, F = mf
        fig, ax = plt.subplots(figsize=(4.5, 6))
        im = ax.pcolormesh(X * 1e3, Y * 1e3, F * 1e3, shading="nearest", cmap="jet")
        sy = _outline(ax, g["params"])
        ax.set_xlim(-0.5 * sy.substrate_width * 1e3 * 0.6, 0.5 * sy.substrate_width * 1e3 * 0.6)
        ax.set_aspect("equal")
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm] (needle exit at 0)")
        ax.set_title(f"mean contact force, {g['label']}\n({len(g['results'])} seeds, steady window)", fontsize=9)
        fig.colorbar(im, ax=ax, label="|F| [mN]")
        fig.tight_layout()
        p = out / f"contour_{g['label']}.png"
        fig.savefig(p, dpi=120)
        plt.close(fig)
        written.append(p)

        fig, ax = plt.subplots(figsize=(6, 4))
        for r in g["results"]:
            prof = r.series.get("force_profile")
            if prof:
                ax.plot(
                    np.array(prof["mean_force_N"], float) * 1e3,
                    np.array(prof["y_m"], float) * 1e3,
                    lw=1,
                    label=f"seed {r.seed}",
                )
        for (_x0, y0, _x1, y1), name, m in zip(sy.regions(), REGIONS, FORCE_METRICS):
            mean, std, _ = g["stats"][m]
            yc = 0.5 * (y0 + y1) * 1e3
            if math.isfinite(mean):
                ax.errorbar(
                    [mean * 1e3], [yc], xerr=[[std * 1e3 if math.isfinite(std) else 0.0]], fmt="s", color="k", ms=4
                )
                ax.annotate(name, (mean * 1e3, yc), fontsize=7, xytext=(4, 2), textcoords="offset points")
        for y in (0.0, sy.y_needle_top, sy.y_barrel_bottom, sy.y_substrate):
            ax.axhline(y * 1e3, color="0.7", lw=0.6)
        ax.set_xlabel("mean contact force |F| [mN]")
        ax.set_ylabel("height y [mm]")
        ax.set_title(f"force vs position, {g['label']} (squares: region means ± std)", fontsize=9)
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        p = out / f"force_position_{g['label']}.png"
        fig.savefig(p, dpi=120)
        plt.close(fig)
        written.append(p)

    if groups:
        written.append(_summary_plot(groups, out, plt))
        written.append(_time_plot(groups, out, plt))
    return written


def _summary_plot(groups, out, plt):
    fig, axes = plt.subplots(1, 4, figsize=(14, 3.8), sharey=False)
    by_d: dict[float, list] = {}
    for g in groups:
        by_d.setdefault(round(g["params"]["nozzle_diameter"], 12), []).append(g)
    for k, (r, m) in enumerate(zip(REGIONS, FORCE_METRICS)):
        ax = axes[k]
        for c, d in enumerate(sorted(by_d)):
            gs = sorted(by_d[d], key=lambda g: g["params"]["needle_length"])
            L = [g["params"]["needle_length"] * 1e3 for g in gs]
            mean = [g["stats"][m][0] * 1e3 for g in gs]
            std = [np.nan_to_num(g["stats"][m][1]) * 1e3 for g in gs]
            ax.errorbar(L, mean, yerr=std, marker="o", capsize=3, color=f"C{c}", label=f"d = {d * 1e6:.0f} µm")
            seed = [
                (ll, SEED_TABLE[(round(d * 1e6), round(ll, 6))][k] * 1e3)
                for ll in L
                if (round(d * 1e6), round(ll, 6)) in SEED_TABLE
            ]
            if seed:
                ax.plot(*zip(*seed), ls="--", marker="x", color=f"C{c}", alpha=0.6)
        ax.set_title(f"{r} (solid: ours ± std, dashed: seed)", fontsize=9)
        ax.set_xlabel("needle length L [mm]")
        ax.set_yscale("log")
        ax.grid(alpha=0.3, which="both")
        if k == 0:
            ax.set_ylabel("mean contact force [mN]")
            ax.legend(fontsize=7)
    fig.tight_layout()
    p = out / "summary.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    return p


def _time_plot(groups, out, plt):
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
    cmap = plt.get_cmap("viridis")
    for k, g in enumerate(groups):
        r = g["results"][0]
        s = r.series.get("extrusion")
        if not s:
            continue
        t = np.array(s["time_s"], float)
        col = cmap(k / max(1, len(groups) - 1))
        a1.plot(t, np.array(s["piston_force_N"], float) * 1e3, color=col, lw=0.8, label=g["label"])
        a2.plot(t, np.array(s["extruded_mass_kg"], float) * 1e6, color=col, lw=1.0)
    a1.set_xlabel("time since the piston started [s]")
    a1.set_ylabel("piston force [mN] (first seed)")
    a2.set_xlabel("time since the piston started [s]")
    a2.set_ylabel("extruded mass [mg] (disc thickness t)")
    for a in (a1, a2):
        a.grid(alpha=0.3)
    if len(groups) <= 16:
        a1.legend(fontsize=6)
    fig.tight_layout()
    p = out / "extrusion_time.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    return p


def write_report(scenario, results, out: Path, swept: list[str]) -> list[Path]:
    """Tables, seed comparison and plots for ``results`` (CaseResult list) into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    groups = group_results(results, list(swept))
    written = write_tables(groups, out)
    written.append(write_seed_comparison(groups, out))
    written += write_plots(groups, out)
    return written
