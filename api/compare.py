"""Metric against parameter with its seed spread, for the study and comparison pages' plots.

Cases that differ only by their packing seed are one point: the mean of the metric over
them, and their spread as the sample standard deviation (n - 1 in the denominator; 0 for a
single seed) and the minimum and maximum. The pages draw mean ± one standard deviation as a
band and every seed as a dot. One line per value of the study's other swept parameters.
"""

from __future__ import annotations

import math
import statistics

from gelsweep.db.models import Case, Study


def _number(v) -> float | None:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def _fmt(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def numeric_metrics(cases: list[Case]) -> list[str]:
    """Numeric metric names of the done cases, in first-seen order."""
    names: list[str] = []
    for c in cases:
        for m, v in (c.result.metrics if c.result else {}).items():
            if _number(v) is not None and m not in names:
                names.append(m)
    return names


def metric_lines(study: Study, cases: list[Case], metric: str, param: str | None) -> list[dict]:
    """Lines of ``metric`` against ``param`` (None: the case index), one per combination of the
    study's other swept parameters: ``{label, x, mean, sd, lo, hi, n, points: [[x, y, case_id]]}``,
    sorted by x. Only done cases with a finite metric and a numeric ``param`` count."""
    others = [p for p in study.swept if p != param]
    groups: dict[str, dict[float, list[tuple[float, str]]]] = {}
    for c in cases:
        if c.status != "done" or c.result is None:
            continue
        y = _number((c.result.metrics or {}).get(metric))
        x = _number(c.params.get(param)) if param else float(c.index)
        if y is None or x is None:
            continue
        label = ", ".join(f"{o}={_fmt(c.params.get(o))}" for o in others)
        groups.setdefault(label, {}).setdefault(x, []).append((y, c.id))
    lines = []
    for label in sorted(groups):
        by_x = groups[label]
        xs = sorted(by_x)
        ys = [[y for y, _ in by_x[x]] for x in xs]
        lines.append(
            {
                "label": label,
                "x": xs,
                "mean": [statistics.fmean(v) for v in ys],
                "sd": [statistics.stdev(v) if len(v) > 1 else 0.0 for v in ys],
                "lo": [min(v) for v in ys],
                "hi": [max(v) for v in ys],
                "n": [len(v) for v in ys],
                "points": [[x, y, cid] for x in xs for y, cid in by_x[x]],
            }
        )
    return lines
