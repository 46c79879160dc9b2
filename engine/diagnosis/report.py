"""The diagnosis report: diagnosis.json, report.md, and its plots (measured vs baseline vs extended, residuals)."""

from __future__ import annotations

import json
import math
from pathlib import Path

from ..jsonsafe import plain

__all__ = ["write_report", "report_markdown"]


def _fmt(v) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        if not math.isfinite(v):
            return "–"
        return f"{v:.4g}"
    return str(v)


def _baseline_error(result: dict) -> str:
    """The baseline's held-out error; for one that cannot follow the measured range, what it is charged and why."""
    b = result.get("baseline") or {}
    if "heldout_error_within_fit" in b:
        return (
            f"{_pct(result['baseline_error'])}, charged as failed past strain {b['simulated_to_strain']:g}, where "
            f"it stops ({_pct(b['heldout_error_within_fit'])} up to it)"
        )
    return _pct(result["baseline_error"])


def _pct(v) -> str:
    return "–" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{100 * v:.1f} %"


def _iv(d: dict, name: str) -> str:
    """' (lo – hi)' from a result's or candidate's ``intervals``; empty if it has none for ``name``."""
    iv = (d.get("intervals") or {}).get(name)
    return f" ({_fmt(iv[0])} – {_fmt(iv[1])})" if iv else ""


def report_markdown(result: dict, plots: list[str]) -> str:
    b = result["baseline"]
    lines = ["# Diagnosis", ""]
    if result["cause"]:
        lines += [
            f"**Cause named: {result['cause']}** — {result['mechanism']}.",
            "",
            "Parameters of the extended model (90 % interval): "
            + ", ".join(f"`{k}` = {_fmt(v)}{_iv(result, k)}" for k, v in result["parameters"].items())
            + ".",
            "",
            f"Held-out error: {_baseline_error(result)} (baseline) → {_pct(result['extended_error'])} (extended), "
            f"a gain of {_pct(result['heldout_gain'])} on data the fits never saw.",
            "",
        ]
    else:
        lines += [
            "**No extension is justified**: none of the candidates lowered the held-out error by "
            f"{_pct(result['criteria']['min_heldout_gain'])} with ΔBIC ≥ {result['criteria']['min_delta_bic']:g}. "
            "The baseline's misfit is within what its parameters and the packing noise explain.",
            "",
            f"Baseline held-out error: {_baseline_error(result)}.",
            "",
        ]
    from .limits import limits_markdown

    lines += limits_markdown(result)
    ps = result.get("packing_spread")
    if ps is not None and isinstance(ps, float) and math.isfinite(ps):
        lines += [
            f"Packing noise: one packing's curve deviates from the mean over the verification packings by "
            f"{_pct(ps)} (RMS, of the measured stress level). The measured specimen is one more packing, so errors "
            "near this level are what the specimen size allows; a larger specimen or more `--seeds` lowers it."
            + (
                f" A candidate must lower the held-out error by more than {result['packing_noise'] * 100:.1f} percentage points, this spread over the square root of the "
                "number of verification packings: every error is that of the mean curve over the same packings."
                if isinstance(result.get("packing_noise"), float) and math.isfinite(result["packing_noise"])
                else ""
            ),
            "",
        ]
    lines += [
        "## Calibrated baseline",
        "",
        "| parameter | best | 90 % interval | posterior mean | 1σ range |",
        "|---|---|---|---|---|",
    ]
    biv = b.get("intervals") or {}
    for k, v in b["parameters"].items():
        u = b["uncertainty"].get(k, {})
        iv = biv.get(k)
        ivs = f"{_fmt(iv[0])} – {_fmt(iv[1])}" if iv else "–"
        lines.append(
            f"| `{k}` | {_fmt(v)} | {ivs} | {_fmt(u.get('mean'))} | {_fmt(u.get('low'))} – {_fmt(u.get('high'))} |"
        )
    lines += [
        "",
        "Intervals (90 %) include the packing noise: "
        + result.get("criteria", {}).get(
            "interval", "likelihood-weighted samples, the residual variance at the best fit as the noise"
        )
        + ".",
    ]
    vs = result.get("verification_seeds") or []
    lines += [
        "",
        f"Training error {_pct(b['train_error'])}, held-out error {_pct(b['heldout_error'])} "
        f"({b['samples']} samples; error = {result['criteria']['error']}). Every error here is that of the "
        f"model's best parameters re-run on {len(vs)} packings the calibration never used (seeds {', '.join(map(str, vs))}), "
        "the same for every model: the best of many noisy samples would look better than it is.",
        "",
    ]
    lines += ["## Where the baseline misses", ""]
    for p in result["patterns"]:
        mark = "**found**" if p["detected"] else "not found"
        lines.append(f"- `{p['name']}`: {mark}. {p['evidence']}")
    lines += [
        "",
        "## Candidate causes",
        "",
        "Each calibrated with the baseline's parameters (a candidate whose parameter can be switched off also "
        "counts the baseline's samples as its own); ΔBIC uses "
        f"{result['criteria']['effective_points']:.1f} effective independent points.",
        "",
        "| candidate | added parameters (90 % interval) | train error | held-out error | held-out gain | ΔBIC | justified |",
        "|---|---|---|---|---|---|---|",
    ]
    for c in sorted(result["candidates"], key=lambda c: -c["heldout_gain"]):
        added = ", ".join(f"`{k}` = {_fmt(c['parameters'].get(k))}{_iv(c, k)}" for k in c["added"])
        if c.get("steered_by"):
            added += f" (search steered by `{c['steered_by']}`)"
        lines.append(
            f"| {c['name']} | {added} | {_pct(c['train_error'])} | {_pct(c['heldout_error'])} | {_pct(c['heldout_gain'])} | {c['delta_bic']:.1f} | {'yes' if c['justified'] else 'no'} |"
        )
    lines += [
        "",
        "## Tests",
        "",
        "| test | conditions | strain rate [1/s] | held out | train points | held-out points |",
        "|---|---|---|---|---|---|",
    ]
    for t in result["tests"]:
        cond = ", ".join(f"{k} = {_fmt(v)}" for k, v in t["conditions"].items()) or "–"
        lines.append(
            f"| {t['id']} | {cond} | {_fmt(t['strain_rate_per_s'])} | {'whole test' if t['held_out_test'] else 'upper strain'} | {t['train_points']} | {t['heldout_points']} |"
        )
    lines += ["", f"{result['simulations']} simulations in {result['wall_time_s']:.0f} s.", ""]
    for p in plots:
        lines.append(f"![{p}]({p})")
    return "\n".join(lines) + "\n"


def _plots(result: dict, out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    curves = result["curves"]
    names = []
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    cmap = plt.get_cmap("tab10")
    for k, c in enumerate(curves):
        e = np.array(c["strain"])
        col = cmap(k % 10)
        held = np.array(c["held_out"], bool)
        m = np.array(c["measured_Pa"]) / 1e3
        axes[0].plot(e[~held], m[~held], "o", ms=3, color=col, label=f"{c['test_id']} measured (fit)")
        axes[0].plot(e[held], m[held], "o", ms=3, mfc="none", color=col, label=f"{c['test_id']} measured (held out)")
        bl = np.array([np.nan if v is None else v for v in c["baseline_Pa"]], float) / 1e3
        ex = np.array([np.nan if v is None else v for v in c["extended_Pa"]], float) / 1e3
        axes[0].plot(e, bl, "--", color=col, lw=1)
        if result["cause"]:
            axes[0].plot(e, ex, "-", color=col, lw=1.5)
        axes[1].plot(
            e, (np.array(c["measured_Pa"]) / 1e3 - bl), ".-", color=col, lw=0.8, label=f"{c['test_id']} baseline"
        )
        if result["cause"]:
            axes[1].plot(
                e,
                (np.array(c["measured_Pa"]) / 1e3 - ex),
                "-",
                color=col,
                lw=1.5,
                alpha=0.6,
                label=f"{c['test_id']} extended",
            )
    axes[0].set_xlabel("strain [-]")
    axes[0].set_ylabel("stress [kPa]")
    axes[0].set_title(
        "measured (dots), baseline (dashed)" + (f", {result['cause']} (solid)" if result["cause"] else "")
    )
    axes[0].legend(fontsize=6)
    axes[1].axhline(0, color="k", lw=0.5)
    axes[1].set_xlabel("strain [-]")
    axes[1].set_ylabel("measured - simulated [kPa]")
    axes[1].set_title("residuals")
    axes[1].legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(out / "curves.png", dpi=120)
    plt.close(fig)
    names.append("curves.png")
    cands = sorted(result["candidates"], key=lambda c: -c["heldout_gain"])
    if cands:
        fig, ax = plt.subplots(figsize=(7, 3.2))
        ax.barh(
            [c["name"] for c in cands],
            [100 * c["heldout_gain"] for c in cands],
            color=["tab:green" if c["justified"] else "tab:gray" for c in cands],
        )
        ax.axvline(100 * result["criteria"]["min_heldout_gain"], color="k", ls=":", lw=1)
        ax.set_xlabel("held-out gain over the baseline [%]")
        ax.invert_yaxis()
        fig.tight_layout()
        fig.savefig(out / "candidates.png", dpi=120)
        plt.close(fig)
        names.append("candidates.png")
    return names


def write_report(result: dict, out_dir) -> list[Path]:
    """diagnosis.json, curves.csv (units in the header), report.md and its PNGs in ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    p = out / "diagnosis.json"
    p.write_text(json.dumps(plain(result), indent=2))  # NaN → null: strict JSON readers accept it
    written.append(p)
    p = out / "curves.csv"
    with p.open("w") as f:
        f.write("test_id,strain,measured_Pa,baseline_Pa,extended_Pa,held_out\n")
        for c in result["curves"]:
            for row in zip(c["strain"], c["measured_Pa"], c["baseline_Pa"], c["extended_Pa"], c["held_out"]):
                f.write(
                    ",".join(
                        [c["test_id"]]
                        + ["" if v is None else (str(int(v)) if isinstance(v, bool) else f"{v:.6g}") for v in row]
                    )
                    + "\n"
                )
    written.append(p)
    plots = _plots(result, out)
    written += [out / n for n in plots]
    p = out / "report.md"
    p.write_text(report_markdown(result, plots))
    written.append(p)
    return written
