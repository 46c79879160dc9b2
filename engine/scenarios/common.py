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


def run_sampled_batch(sb, test_phase: int, label: str, progress: ProgressFn | None, before_snapshots_end=None) -> float:
    """Run a walled scenario's batch ``sb`` (its ``sim``, ``batch``, ``worlds``, ``cfg`` rows with
    ``samples``, ``progress`` struct array with ``phase`` and ``sample``, ``max_steps``, ``device``)
    to its end; returns the wall time [s].

    Progress is 0.2 over the phases before ``test_phase`` and 0.8 over the test's samples;
    snapshots (when asked) are taken at the samples. ``before_snapshots_end()`` runs after
    the last step, before the snapshots close (the state each world stopped in).
    """
    from .. import snapshots

    W = len(sb.worlds)
    samples = np.array([c["samples"] for c in sb.cfg])
    snap = snapshots.recorder_for(sb.batch, [w.case.id for w in sb.worlds], lambda: sb.progress.numpy()["sample"])

    def report(status):
        if snap is not None:
            snap.poll()
        if progress is None:
            return
        st = sb.progress.numpy()
        phase = st["phase"]
        frac = np.where(
            status != 0,
            1.0,
            np.where(phase == test_phase, 0.2 + 0.8 * st["sample"] / np.maximum(samples, 1), 0.2 * phase / test_phase),
        )
        progress(float(frac.mean()), f"{label}: {int(np.count_nonzero(status))}/{W} worlds finished")

    chunk = 200 if sb.device == "cpu" else 1000
    wall = sb.sim.run(sb.max_steps, chunk=chunk, progress=report if progress is not None or snap is not None else None)
    if before_snapshots_end is not None:
        before_snapshots_end()
    if snap is not None:
        snap.finish()
    return wall
