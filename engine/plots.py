"""Plots of a run's results (matplotlib, Agg: no display needed), and the axis labels that the
command line's plots and the service's pages share: a symbol with its unit (σ [kPa], ε [-]),
stresses drawn in kPa in both."""

from __future__ import annotations

from pathlib import Path

__all__ = ["plot_results", "axis_label", "plot_scale", "SYMBOLS"]

# symbol of a column, metric or parameter on a plot's axis; others keep their name
SYMBOLS = {
    "strain": "ε",
    "stress_Pa": "σ",
    "modulus_Pa": "E",
    "modulus_1pct_Pa": "E (0-1 %)",
    "peak_stress_Pa": "σ_peak",
    "residual_stress_Pa": "σ_residual",
    "normal_stress_Pa": "σ_n",
    "seating_stress_Pa": "σ_seat",
    "porosity_reached": "n",
    "coordination": "Z",
    "inertial_number_max": "I_max",
    "max_overlap": "δ_max/r",
    "measured_cor": "e_measured",
    "kinetic_energy_ratio": "KE_after/KE_before",
    "contact_duration_s": "t_contact",
    "repose_angle_deg": "θ_repose",
    "heap_height_m": "h_heap",
    "runout_m": "x_runout",
    "time_s": "t",
    "piston_force_N": "F_piston",
    "entry_force_N": "F_entry",
    "center_force_N": "F_centre",
    "exit_force_N": "F_exit",
    "substrate_force_N": "F_substrate",
    "extruded_mass_kg": "m_extruded",
    # parameters
    "cor": "e",
    "friction": "μ",
    "wall_friction": "μ_wall",
    "platen_friction": "μ_platen",
    "stiffness_ratio": "k_n/k_s",
    "modulus": "E_c",
    "density": "ρ",
    "radius": "r",
    "radius_spread": "s",
    "porosity": "n_target",
    "local_damping": "α",
    "platen_speed": "v_platen",
    "rolling_friction": "μ_r",
    "relaxation_time": "τ_relax",
    "adhesion": "σ_a",
    "stiffness_exponent": "m",
    "relative_humidity": "RH",
    "water_content": "ω_c",
    "hamaker": "A",
    "z0": "z0",
}
# in shear the curve is γ against τ, its slope a shear modulus (compression.py's loading=shear)
SHEAR_SYMBOLS = {
    "strain": "γ",
    "stress_Pa": "τ",
    "modulus_Pa": "G",
    "modulus_1pct_Pa": "G (0-1 %)",
    "peak_stress_Pa": "τ_peak",
    "residual_stress_Pa": "τ_residual",
}
# units drawn in another unit than the stored SI one: (drawn unit, factor)
PLOT_UNITS = {"Pa": ("kPa", 1e-3)}


def _strip_unit(name: str, unit: str) -> str:
    """``piston_force_N`` → ``piston_force``; names that do not end in their unit stay."""
    num, _, den = unit.partition("/")
    spellings = [unit] if not den else [f"{num}_per_{den}", f"{num}_{den}"] if num != "1" else [f"per_{den}"]
    for sp in spellings:
        if name.endswith("_" + sp):
            return name[: -len(sp) - 1]
    return name


def plot_scale(unit: str) -> tuple[str, float]:
    """(unit drawn, factor from the stored unit): Pa is drawn in kPa."""
    return PLOT_UNITS.get(unit, (unit or "-", 1.0))


def axis_label(name: str, unit: str, loading: str | None = None) -> str:
    """Axis label: symbol and the drawn unit, ``σ [kPa]`` for stress_Pa, ``ε [-]`` for strain."""
    symbol = (SHEAR_SYMBOLS.get(name) if loading == "shear" else None) or SYMBOLS.get(name) or _strip_unit(name, unit)
    return f"{symbol} [{plot_scale(unit)[0]}]"


def _loading(results) -> str | None:
    """``shear`` when every result is a shear test, ``mixed`` when some are, else None."""
    kinds = {r.params.get("loading", "compression") for r in results}
    return "shear" if kinds == {"shear"} else "mixed" if "shear" in kinds else None


def _label(r, swept):
    if not swept:
        return f"case {r.id} (seed {r.seed})"
    return (
        ", ".join(f"{n}={r.params[n]:g}" if isinstance(r.params[n], float) else f"{n}={r.params[n]}" for n in swept)
        + f" (seed {r.seed})"
    )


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
            ax.plot(
                s["strain"],
                [v / 1e3 for v in s["stress_Pa"]],
                color=cmap(k / max(1, len(drawn) - 1)),
                lw=1.2,
                ls="--" if failed else "-",
                label=label,
            )
            if failed:
                ax.plot(s["strain"][-1], s["stress_Pa"][-1] / 1e3, "x", color="C3")
        bonded = [(k, r) for k, r in enumerate(drawn) if "bonds_broken" in r.series["stress_strain"]]
        if bonded:
            # a bonded specimen's breakage beside its stress: the softening follows the bonds
            ax_b = ax.twinx()
            for k, r in bonded:
                s = r.series["stress_strain"]
                ax_b.plot(s["strain"], s["bonds_broken"], color=cmap(k / max(1, len(drawn) - 1)), lw=0.8, ls=":")
            ax_b.set_ylabel("bonds broken [-] (dotted)")
        loading = _loading(drawn)
        if loading == "mixed":
            ax.set_xlabel("ε (compression) or γ (shear) [-]")
            ax.set_ylabel("σ or τ on the top platen [kPa]")
        else:
            ax.set_xlabel(axis_label("strain", "-", loading))
            ax.set_ylabel(axis_label("stress_Pa", "Pa", loading))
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
            loading = _loading(done)
            x_unit = next((q.unit for q in scenario.params if q.name == x_name), "-")
            unit = "Pa" if metric.endswith("_Pa") else "-"
            fig, ax = plt.subplots(figsize=(6, 4))
            f = plot_scale(unit)[1]
            ax.plot(xs, [_scaled(r.metrics.get(metric), f) for r in done], "o")
            ax.set_ylabel(axis_label(metric, unit, loading))
            if scenario.name == "compression":
                ax2 = ax.twinx()
                ax2.plot(xs, [_scaled(r.metrics.get("peak_stress_Pa"), f) for r in done], "s", color="C1")
                ax2.set_ylabel(axis_label("peak_stress_Pa", "Pa", loading), color="C1")
            ax.set_xlabel(axis_label(x_name, x_unit))
            ax.grid(alpha=0.3)
            fig.tight_layout()
            p = out / f"{metric}_vs_{x_name}.png"
            fig.savefig(p, dpi=120)
            plt.close(fig)
            written.append(p)
    return written


def _scaled(v, factor: float):
    return v * factor if isinstance(v, (int, float)) and not isinstance(v, bool) else float("nan")
