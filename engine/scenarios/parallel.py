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
import signal
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

from .base import Case, CaseResult, ProgressFn

_share = None  # in a child: the shared array of sub-batch progress fractions


def _init(share) -> None:
    global _share
    _share = share
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle: it stops the children


def _run_group(scenario: str, k: int, cases: list[Case], snaps=None) -> list[CaseResult]:  # in a child
    from .. import snapshots
    from . import get

    def report(frac: float, msg: str = "") -> None:
        _share[k] = float(frac)

    with snapshots.recording(snaps):  # the parent's request, if any: a spawned child starts without it
        out = get(scenario).run(cases, device="cpu", progress=report)
    _share[k] = 1.0
    return out


def deal(n_cases: int, jobs: int) -> list[list[int]]:
    """Case indices per sub-batch: round-robin over ``min(jobs, n_cases)`` sub-batches."""
    n = max(1, min(jobs, n_cases))
    return [list(range(k, n_cases, n)) for k in range(n)]


def run_split(
    scenario: str,
    cases: list[Case],
    device: str,
    jobs: int = 1,
    progress: ProgressFn | None = None,
    poll_s: float = 0.2,
) -> list[CaseResult]:
    """Run ``cases`` of ``scenario``; on CPU in ``jobs`` processes; one result per case, in order.

    On CUDA, or with ``jobs`` = 1 (or a single case), they run as one batch in this process.
    Each call starts its processes afresh (a second or two each: an interpreter, Warp, the
    cached kernels). If a sub-batch raises, the others are stopped and the error names the
    sub-batch's cases. A script that calls this with ``jobs`` > 1 needs the
    ``if __name__ == "__main__":`` guard of spawned processes.
    """
    from .. import snapshots
    from . import get

    groups = deal(len(cases), jobs if device == "cpu" else 1)
    if len(groups) <= 1:
        return get(scenario).run(cases, device=device, progress=progress)
    ctx = mp.get_context("spawn")  # a fresh interpreter: no forked Warp runtime
    share = ctx.Array("d", len(groups), lock=False)
    results: list[CaseResult | None] = [None] * len(cases)
    pool = ProcessPoolExecutor(len(groups), mp_context=ctx, initializer=_init, initargs=(share,))
    try:
        futures = {
            pool.submit(_run_group, scenario, k, [cases[i] for i in g], snapshots.active()): k
            for k, g in enumerate(groups)
        }
        pending = set(futures)
        while pending:
            done, pending = wait(pending, timeout=poll_s, return_when=FIRST_COMPLETED)
            for f in done:
                g = groups[futures[f]]
                try:
                    out = f.result()
                except Exception as e:
                    ids = ", ".join(cases[i].id for i in g)
                    raise RuntimeError(
                        f"sub-batch {futures[f] + 1}/{len(groups)} (cases {ids}) failed: {type(e).__name__}: {e}"
                    ) from e
                assert len(out) == len(g), "a sub-batch returned a result per case"
                for i, r in zip(g, out):
                    results[i] = r
            if progress is not None:
                progress(
                    sum(share[k] * len(g) for k, g in enumerate(groups)) / len(cases),
                    f"{len(groups) - len(pending)}/{len(groups)} sub-batches finished",
                )
    except BaseException:
        # no waiting for the other sub-batches (they may run for hours): stop them now
        procs = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            proc.terminate()
        raise
    pool.shutdown(wait=True)
    return results  # type: ignore[return-value]
