"""Server-side plots (matplotlib, Agg) as SVG: overlaid curves and metrics against a swept parameter."""

from __future__ import annotations

import io
import threading

import matplotlib

matplotlib.use("Agg")
from matplotlib.figure import Figure  # noqa: E402

from gelsweep.engine.plots import axis_label, plot_scale  # noqa: E402  (the command line's labels and units)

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


def _scaled(values, factor: float) -> list:
    return [v * factor if isinstance(v, (int, float)) else v for v in values] if factor != 1.0 else list(values)


def curves_svg(
    curves: list[tuple],
    x: str,
    y: str,
    x_unit: str,
    y_unit: str,
    title: str,
    loading: str | None = None,
    empty: str = "no curves yet",
) -> bytes:
    """One line per (legend label, series[, failed]) tuple, y against x; a failed case's curve (to its failure) dashed, ending in a ×.

    Axes carry symbols and the units they are drawn in, as the command line's plots
    (engine/plots.py: σ [kPa], ε [-]); ``empty`` is written where no curve is drawn.
    """
    fx, fy = plot_scale(x_unit)[1], plot_scale(y_unit)[1]
    with _lock:
        fig = Figure(figsize=(6.4, 4.0))
        ax = fig.add_subplot()
        drawn = 0
        for legend, s, *flag in curves:
            if x in s and y in s and len(s[x]):
                failed = bool(flag and flag[0])
                xs, ys = _scaled(s[x], fx), _scaled(s[y], fy)
                (line,) = ax.plot(xs, ys, label=legend, lw=1.4, ls="--" if failed else "-")
                if failed:
                    ax.plot(xs[-1], ys[-1], "x", color=line.get_color())
                drawn += 1
        ax.set_xlabel(axis_label(x, x_unit, loading))
        ax.set_ylabel(axis_label(y, y_unit, loading))
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3)
        if drawn and drawn <= 12:
            ax.legend(fontsize=8, frameon=False)
        if not drawn:
            ax.text(0.5, 0.5, empty, ha="center", va="center", transform=ax.transAxes, wrap=True)
        return _svg(fig)


def metrics_svg(
    points: dict[str, dict[str, list[tuple[float, float]]]],
    x: str,
    x_unit: str,
    units: dict[str, str],
    loading: str | None = None,
    empty: str = "no results yet",
) -> bytes:
    """One panel per metric, against the swept parameter ``x``: every case as a dot, the mean over
    seeds as a line; one line per group (the values of the other swept parameters). Each panel
    is titled with the metric's name, its axes with symbols and units (``E [kPa]``)."""
    names = list(points) or [""]
    with _lock:
        fig = Figure(figsize=(3.4 * len(names), 3.2))
        for k, name in enumerate(names):
            ax = fig.add_subplot(1, len(names), k + 1)
            groups = points.get(name, {})
            fy = plot_scale(units.get(name, "-"))[1]
            for g, (group, pts) in enumerate(sorted(groups.items())):
                xs = sorted({u for u, _ in pts})
                means = [fy * sum(v for u, v in pts if u == xv) / sum(1 for u, _ in pts if u == xv) for xv in xs]
                color = f"C{g % 10}"
                ax.plot([u for u, _ in pts], [fy * v for _, v in pts], "o", ms=4, alpha=0.5, color=color)
                ax.plot(xs, means, "-", color=color, label=group or None)
            if not name:
                ax.text(0.5, 0.5, empty, ha="center", va="center", transform=ax.transAxes, wrap=True)
                continue
            ax.set_title(name, fontsize=9)
            ax.set_xlabel(axis_label(x, x_unit))
            ax.set_ylabel(axis_label(name, units.get(name, "-"), loading))
            ax.grid(alpha=0.3)
            if k == 0 and 1 < len(groups) <= 10:
                ax.legend(fontsize=7, frameon=False)
        fig.tight_layout()
        return _svg(fig)


def plot_metrics(scenario: str, available: list[str]) -> list[str]:
    pref = [m for m in PREFERRED_METRICS.get(scenario, []) if m in available]
    return pref or [m for m in available if m not in SKIP_METRICS][:3]
