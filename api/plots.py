"""Server-side plots (matplotlib, Agg) as SVG: overlaid curves and metrics against a swept parameter."""

from __future__ import annotations

import io
import threading

import matplotlib

matplotlib.use("Agg")
from matplotlib.figure import Figure  # noqa: E402

# metrics shown against the swept parameter, per scenario (others: the first numeric ones)
PREFERRED_METRICS = {
    "compression": ["modulus_Pa", "peak_stress_Pa"],
    "collision": ["measured_cor"],
    "extrusion": ["entry_force_N", "center_force_N", "exit_force_N", "substrate_force_N"],
}
# the curve overlaid on a study page: (series, x column, y column); others: the first two columns
PREFERRED_CURVES = {
    "compression": ("stress_strain", "strain", "stress_Pa"),
    "extrusion": ("extrusion", "time_s", "piston_force_N"),
}
SKIP_METRICS = {"wall_time_s", "batch_wall_time_s", "batch_size", "particle_steps", "steps"}
_lock = threading.Lock()  # matplotlib's font and text caches are not thread-safe


def _svg(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="svg", bbox_inches="tight")
    return buf.getvalue()


def label(name: str, unit: str) -> str:
    """Axis label with its unit, unless the name already ends in it (``stress_Pa``)."""
    if unit in ("", "-") or name.endswith("_" + unit.replace("/", "_")):
        return name
    return f"{name} [{unit}]"


def curves_svg(curves: list[tuple], x: str, y: str, x_unit: str, y_unit: str, title: str) -> bytes:
    """One line per (legend label, series[, failed]) tuple, y against x; a failed case's curve (to its failure) dashed, ending in a ×."""
    with _lock:
        fig = Figure(figsize=(6.4, 4.0))
        ax = fig.add_subplot()
        drawn = 0
        for legend, s, *flag in curves:
            if x in s and y in s and len(s[x]):
                failed = bool(flag and flag[0])
                line, = ax.plot(s[x], s[y], label=legend, lw=1.4, ls="--" if failed else "-")
                if failed:
                    ax.plot(s[x][-1], s[y][-1], "x", color=line.get_color())
                drawn += 1
        ax.set_xlabel(label(x, x_unit))
        ax.set_ylabel(label(y, y_unit))
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3)
        if drawn and drawn <= 12:
            ax.legend(fontsize=8, frameon=False)
        if not drawn:
            ax.text(0.5, 0.5, "no curves yet", ha="center", va="center", transform=ax.transAxes)
        return _svg(fig)


def metrics_svg(points: dict[str, dict[str, list[tuple[float, float]]]], x: str, x_unit: str,
                units: dict[str, str]) -> bytes:
    """One panel per metric, against the swept parameter ``x``: every case as a dot, the mean over
    seeds as a line; one line per group (the values of the other swept parameters)."""
    names = list(points) or ["(no results yet)"]
    with _lock:
        fig = Figure(figsize=(3.4 * len(names), 3.2))
        for k, name in enumerate(names):
            ax = fig.add_subplot(1, len(names), k + 1)
            groups = points.get(name, {})
            for g, (group, pts) in enumerate(sorted(groups.items())):
                xs = sorted({u for u, _ in pts})
                means = [sum(v for u, v in pts if u == xv) / sum(1 for u, _ in pts if u == xv) for xv in xs]
                color = f"C{g % 10}"
                ax.plot([u for u, _ in pts], [v for _, v in pts], "o", ms=4, alpha=0.5, color=color)
                ax.plot(xs, means, "-", color=color, label=group or None)
            ax.set_xlabel(label(x, x_unit))
            ax.set_ylabel(label(name, units.get(name, "-")))
            ax.grid(alpha=0.3)
            if k == 0 and 1 < len(groups) <= 10:
                ax.legend(fontsize=7, frameon=False)
        fig.tight_layout()
        return _svg(fig)


def plot_metrics(scenario: str, available: list[str]) -> list[str]:
    pref = [m for m in PREFERRED_METRICS.get(scenario, []) if m in available]
    return pref or [m for m in available if m not in SKIP_METRICS][:3]
