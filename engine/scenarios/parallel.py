"""CPU cases in several processes: Warp runs a CPU batch on one thread, so a sweep on a
machine of several cores splits its cases into sub-batches that run side by side.

Batch invariance makes this exact: a case's curves and metrics are bit-identical whichever
cases share its batch (tested), so the split changes only ``batch_size`` and
``batch_wall_time_s``. Cases are dealt round-robin, so that neighbours in a sweep (often of
similar cost: a stiffer contact means more steps) land in different sub-batches and the
sub-batches finish at about the same time.
"""

from __future__ import annotations

import multiprocessing as mp
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

from .base import Case, CaseResult, ProgressFn

_share = None  # in a child: the shared array of sub-batch progress fractions


def _init(share) -> None:
    global _share
    _share = share


def _run_group(scenario: str, k: int, cases: list[Case]) -> list[CaseResult]:  # in a child
    from . import get

    def report(frac: float, msg: str = "") -> None:
        _share[k] = float(frac)

    out = get(scenario).run(cases, device="cpu", progress=report)
    _share[k] = 1.0
    return out


def deal(n_cases: int, jobs: int) -> list[list[int]]:
    """Case indices per sub-batch: round-robin over ``min(jobs, n_cases)`` sub-batches."""
    n = max(1, min(jobs, n_cases))
    return [list(range(k, n_cases, n)) for k in range(n)]


def run_on_cpus(scenario: str, cases: list[Case], jobs: int, progress: ProgressFn | None = None, poll_s: float = 0.2) -> list[CaseResult]:
    """Run ``cases`` of ``scenario`` on CPU in ``jobs`` processes; one result per case, in order.

    ``jobs`` = 1 (or a single case) runs them as one batch in this process.
    """
    from . import get

    groups = deal(len(cases), jobs)
    if len(groups) <= 1:
        return get(scenario).run(cases, device="cpu", progress=progress)
    ctx = mp.get_context("spawn")  # a fresh interpreter: no forked Warp runtime
    share = ctx.Array("d", len(groups), lock=False)
    results: list[CaseResult | None] = [None] * len(cases)
    with ProcessPoolExecutor(len(groups), mp_context=ctx, initializer=_init, initargs=(share,)) as pool:
        futures = {pool.submit(_run_group, scenario, k, [cases[i] for i in g]): g for k, g in enumerate(groups)}
        pending = set(futures)
        while pending:
            done, pending = wait(pending, timeout=poll_s, return_when=FIRST_COMPLETED)
            for f in done:
                for i, r in zip(futures[f], f.result()):
                    results[i] = r
            if progress is not None:
                progress(sum(share) / len(groups), f"{len(groups) - len(pending)}/{len(groups)} sub-batches finished")
    return results  # type: ignore[return-value]
