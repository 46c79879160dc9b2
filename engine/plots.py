"""Plots of a run's results (matplotlib, Agg: no display needed)."""

from __future__ import annotations

from pathlib import Path

__all__ = ["plot_results"]


def _label(r, swept):
    if not swept:
        return f"case {r.id} (seed {r.seed})"
    return ", ".join(f"{n}={r.params[n]:g}" if isinstance(r.params[n], float) else f"{n}={r.params[n]}" for n in swept) + f" (seed {r.seed})"


def plot_results(scenario, results, out: Path, swept: list[str]) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    done = [r for r in results if r.status == "done"]
    written = []
    # a case that failed while loading keeps its curve up to the failure: drawn dashed, marked failed
    drawn = [r for r in results if r.series.get("stress_strain", {}).get("strain")]
    if "stress_strain" in scenario.series_columns and drawn:
        fig, ax = plt.subplots(figsize=(7, 4.5))
        cmap = plt.get_cmap("viridis")
        for k, r in enumerate(drawn):
            s = r.series["stress_strain"]
            failed = r.status != "done"
            label = _label(r, swept) + (f", failed at {s['strain'][-1]:.3g}" if failed else "")
            ax.plot(s["strain"], [v / 1e3 for v in s["stress_Pa"]], color=cmap(k / max(1, len(drawn) - 1)), lw=1.2, ls="--" if failed else "-", label=label)
            if failed:
                ax.plot(s["strain"][-1], s["stress_Pa"][-1] / 1e3, "x", color="C3")
        loadings = {r.params.get("loading", "compression") for r in drawn}
        if loadings == {"shear"}:
            ax.set_xlabel("shear strain γ = Δx/H0 [-]")
            ax.set_ylabel("shear stress τ = F_x/(L t) [kPa]")
        elif "shear" in loadings:
            ax.set_xlabel("strain ε = Δh/H0 (compression) or γ = Δx/H0 (shear) [-]")
            ax.set_ylabel("stress σ or τ on the top platen [kPa]")
        else:
            ax.set_xlabel("strain ε = Δh/H0 [-]")
            ax.set_ylabel("nominal stress σ = F/(L t) [kPa]")
        n_failed = len(drawn) - sum(r.status == "done" for r in drawn)
        ax.set_title(f"{scenario.name}: stress-strain" + (f" ({n_failed} failed, dashed to ×)" if n_failed else ""))
        ax.grid(alpha=0.3)
        if len(drawn) <= 16:
            ax.legend(fontsize=7)
        fig.tight_layout()
        p = out / "curves.png"
        fig.savefig(p, dpi=120)
        plt.close(fig)
        written.append(p)
    metric = {"compression": "modulus_Pa", "collision": "measured_cor"}.get(scenario.name)
    if metric and swept and done:
        x_name = swept[0]
        xs = [r.params[x_name] for r in done]
        if all(isinstance(x, (int, float)) for x in xs):
            fig, ax = plt.subplots(figsize=(6, 4))
            ax.plot(xs, [r.metrics.get(metric) for r in done], "o")
            if scenario.name == "compression":
                ax2 = ax.twinx()
                ax2.plot(xs, [r.metrics.get("peak_stress_Pa") for r in done], "s", color="C1")
                ax2.set_ylabel("peak stress [Pa]", color="C1")
            ax.set_xlabel(x_name)
            ax.set_ylabel(metric)
            ax.grid(alpha=0.3)
            fig.tight_layout()
            p = out / f"{metric}_vs_{x_name}.png"
            fig.savefig(p, dpi=120)
            plt.close(fig)
            written.append(p)
    return written
