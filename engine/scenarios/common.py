"""Shared plumbing for batched scenarios: build worlds, run one batch, collect results."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from ..model import critical_timestep
from ..params import ParamError
from .base import Case, CaseResult, ProgressFn


def time_steps(factor: float, mat, r_min: float, r_max: float) -> tuple[float, float]:
    """(genesis step, test step) [s]: ``factor`` of each phase's critical step.

    Genesis runs dry and frictionless, so only the normal contact mode bounds its step;
    the test's friction adds the shear mode, the tighter one at strong damping.
    """
    return factor * critical_timestep(mat, r_min, r_max, frictionless=True), factor * critical_timestep(
        mat, r_min, r_max
    )


def with_overrides(params, **defaults):
    """Copy a parameter table, changing some defaults (same names, units and bounds)."""
    from dataclasses import replace

    out = []
    for p in params:
        out.append(replace(p, default=defaults[p.name]) if p.name in defaults else p)
    return tuple(out)


def run_batch(
    cases: list[Case],
    build: Callable[[Case], Any],
    simulate: Callable[[list[Any], str, ProgressFn | None], list[dict]],
    device: str,
    progress: ProgressFn | None,
) -> list[CaseResult]:
    """Build a world per case (bad cases fail alone), simulate the good ones together.

    ``build(case)`` returns a scenario-specific world description or raises
    ParamError/ValueError; ``simulate(worlds, device, progress)`` returns, per world,
    ``{"status", "error", "metrics", "series"}``.
    """
    results: list[CaseResult | None] = [None] * len(cases)
    built, where = [], []
    for k, case in enumerate(cases):
        try:
            built.append(build(case))
            where.append(k)
        except (ParamError, ValueError) as e:
            results[k] = CaseResult(case.id, case.params, case.seed, "failed", str(e))
    if built:
        t0 = time.perf_counter()
        outs = simulate(built, device, progress)
        wall = time.perf_counter() - t0
        for k, out in zip(where, outs):
            case = cases[k]
            metrics = dict(out.get("metrics", {}))
            metrics.setdefault("batch_wall_time_s", wall)
            metrics.setdefault("batch_size", len(built))
            results[k] = CaseResult(
                case.id, case.params, case.seed, out["status"], out.get("error"), metrics, out.get("series", {})
            )
    return results  # type: ignore[return-value]


def progress_bar(total_worlds: int, label: str, user: ProgressFn | None, enabled: bool = True):
    """A callback for Simulator.run that reports the fraction of finished worlds."""

    def cb(status: np.ndarray, frac: float | None = None):
        done = int(np.count_nonzero(status != 0))
        f = frac if frac is not None else done / max(1, total_worlds)
        if user is not None:
            user(f, f"{label}: {done}/{total_worlds} worlds finished")

    return cb
