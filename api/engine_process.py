"""Run engine batches in a child process, so a busy engine never holds the API's GIL.

The child is started once (spawn), imports the engine, and then runs one batch per
request over a pipe; it reports progress through a shared double. It runs at a lower
priority (nice +5) so that, on a small machine, HTTP requests are served first. A crash
in the child (a segfault in a kernel, a kill) gives that batch back to the worker, which runs its
cases again under the attempt limit (:class:`EngineDied`), and the next batch starts a new child.
The child ends with its parent (within a second of the worker's death, even mid-batch).

A batch message is ``("batch", scenario, cases, device, snapshots)``: ``snapshots`` is an
gelsweep.engine.snapshots.SnapshotRequest (interval and folder) or None; the child runs the batch
inside it, so the VTK files land in that folder (``case_<id>/``) on the worker's file
system, where the worker picks them up: the reply stays the list of results.

A diagnosis (one long job of many batches) runs in the same child: the parent names the
runner (``gelsweep.api.diagnosis:execute``) and the job; the child sends its progress, fraction and
message, over the pipe before the result.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
import threading
import time
from collections.abc import Callable
from multiprocessing.context import SpawnProcess
from typing import Any

log = logging.getLogger("gelsweep.engine")


class EngineError(RuntimeError):
    """The child ran the job and it raised; the message is the child's ``"Type: reason"``."""


class EngineDied(RuntimeError):
    """The child died (killed, out of memory, a crash in a kernel) before it answered: not the cases'
    verdict, so the worker runs them again, under the attempt limit of an expired lease."""


def _die_with_parent(parent: int, every_s: float = 0.5) -> None:
    """In the child: end when the parent (the worker) ends, even in the middle of a batch.

    A watchdog thread polls the parent's pid (an orphan is handed to another parent). Not
    prctl(PR_SET_PDEATHSIG): its signal comes when the parent *thread* that started the child
    ends, and the children of sub-batches are started from short-lived threads.
    """

    def watch():
        while True:
            if os.getppid() != parent:
                os._exit(1)
            time.sleep(every_s)

    if os.getppid() != parent:  # gone before this child got here
        os._exit(1)
    threading.Thread(target=watch, daemon=True, name="gelsweep-parent-watch").start()


class _PipeProgress:
    """In the child: progress reports as ``("progress", fraction, message)`` messages, at most every ``every_s``."""

    def __init__(self, conn, every_s: float = 0.1):
        self.conn, self.every_s, self.last = conn, every_s, float("-inf")

    def __call__(self, fraction: float, message: str = "") -> None:
        now = time.monotonic()
        if now - self.last >= self.every_s:
            self.last = now
            self.conn.send(("progress", float(fraction), str(message)[:500]))


def _serve(conn, progress, nice: int, parent: int | None = None) -> None:  # in the child
    if parent is not None:
        _die_with_parent(parent)
    try:
        os.nice(nice)
    except OSError:
        pass

    def report(fraction: float, message: str = "") -> None:
        progress.value = float(fraction)

    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return  # the parent went away
        try:
            if message[0] == "diagnosis":
                from .diagnosis import resolve

                _, runner, job, device = message
                out = resolve(runner)(job, device=device, progress=_PipeProgress(conn))
            else:
                from gelsweep.engine import scenarios, snapshots

                _, name, cases, device, request = message
                with snapshots.recording(request):
                    out = scenarios.get(name).run(cases, device=device, progress=report)
            conn.send((True, out))
        except Exception as exc:  # the job fails with the reason; the child lives on
            conn.send((False, f"{type(exc).__name__}: {exc}"))


class EngineProcess:
    def __init__(self, nice: int = 5, poll_s: float = 0.2):
        self.ctx = mp.get_context("spawn")
        self.nice, self.poll_s = nice, poll_s
        self.proc: SpawnProcess | None = None
        self._lock = threading.Lock()  # start and close may come from different threads (a pool, Worker.stop)

    def _start(self) -> None:
        self.conn, child = self.ctx.Pipe()
        self.progress = self.ctx.Value("d", 0.0)
        self.proc = self.ctx.Process(
            target=_serve, args=(child, self.progress, self.nice, os.getpid()), daemon=True, name="gelsweep-engine"
        )
        self.proc.start()
        child.close()

    def run(
        self,
        scenario: str,
        cases: list,
        device: str,
        progress: Callable[[float, str], None],
        cancel: threading.Event | None = None,
        snapshots=None,
    ) -> list:
        """One engine batch: the scenario's results, or RuntimeError with the reason (at once if ``cancel`` is set).

        ``snapshots``: a gelsweep.engine.snapshots.SnapshotRequest, whose folder receives the cases' VTK files."""
        return self._call(("batch", scenario, cases, device, snapshots), progress, shared_progress=True, cancel=cancel)

    def run_diagnosis(self, runner: str, job: dict, device: str, progress: Callable[[float, str], None]) -> Any:
        """One diagnosis: what ``runner`` (``module:function``) returns for ``job``, or RuntimeError with the reason."""
        return self._call(("diagnosis", runner, job, device), progress, shared_progress=False)

    def _call(
        self,
        message: tuple,
        progress: Callable[[float, str], None],
        shared_progress: bool,
        cancel: threading.Event | None = None,
    ) -> Any:
        with self._lock:  # a close() after this sees the started child; one before it, the cancel
            if cancel is not None and cancel.is_set():
                raise RuntimeError("cancelled: another sub-batch of the batch failed or the worker stopped")
            if self.proc is None or not self.proc.is_alive():
                self._start()
            proc, conn, shared = self.proc, self.conn, self.progress
        shared.value = 0.0
        try:
            conn.send(message)
            while True:
                if not conn.poll(self.poll_s):
                    if not proc.is_alive():  # type: ignore[union-attr]  # _start() has just set self.proc
                        raise EOFError
                    if shared_progress:
                        progress(shared.value, "")
                    continue
                reply = conn.recv()
                if len(reply) == 3 and reply[0] == "progress":
                    progress(reply[1], reply[2])
                    continue
                ok, payload = reply
                break
        except (EOFError, OSError):
            proc.join(5)  # type: ignore[union-attr]  # _start() has just set self.proc
            with self._lock:
                if self.proc is proc:
                    self.proc = None
            raise EngineDied(f"engine process died (exit code {proc.exitcode})") from None  # type: ignore[union-attr]  # _start() has just set self.proc
        if not ok:
            raise EngineError(payload)
        return payload

    def close(self) -> None:
        with self._lock:
            proc, self.proc = self.proc, None
        if proc is not None and proc.is_alive():
            proc.terminate()
            proc.join(5)


class EnginePool:
    """Engine child processes that split a CPU batch between them (``engine_jobs``).

    Warp runs a CPU batch on one thread; the cases are dealt round-robin into one sub-batch
    per child (gelsweep.engine.scenarios.parallel.deal), which batch invariance makes exact: each
    case's result is what it would be in one batch, but for ``batch_size`` and
    ``batch_wall_time_s``. The children live across batches, so a batch pays no start-up.
    A diagnosis runs in the first child. If a sub-batch fails, the other children are
    stopped at once (they restart with the next batch) and the error names its cases.
    """

    def __init__(self, jobs: int = 1, nice: int = 5, procs: list | None = None):
        self.procs = procs if procs is not None else [EngineProcess(nice=nice) for _ in range(max(1, jobs))]
        self._cancel = threading.Event()  # the running batch's: set by a failing sub-batch or close()

    def run(
        self, scenario: str, cases: list, device: str, progress: Callable[[float, str], None], snapshots=None
    ) -> list:
        """One engine batch over the children: one result per case, in order, or RuntimeError with the reason.

        ``snapshots`` (a SnapshotRequest or None) goes to every child: each writes its own cases' folders."""
        from gelsweep.engine.scenarios.parallel import deal

        extra = {} if snapshots is None else {"snapshots": snapshots}
        groups = deal(len(cases), len(self.procs) if device == "cpu" else 1)
        if len(groups) == 1:
            return self.procs[0].run(scenario, cases, device, progress, **extra)
        cancel = self._cancel = threading.Event()
        done = [0.0] * len(groups)
        results: list = [None] * len(cases)
        errors: list[tuple[int, Exception]] = []
        lock = threading.Lock()

        def one(k: int) -> None:
            def report(fraction: float, message: str = "") -> None:
                done[k] = fraction
                progress(sum(f * len(g) for f, g in zip(done, groups)) / len(cases), f"{len(groups)} sub-batches")

            try:
                out = self.procs[k].run(scenario, [cases[i] for i in groups[k]], device, report, cancel=cancel, **extra)
                for i, r in zip(groups[k], out, strict=True):
                    results[i] = r
            except Exception as exc:
                with lock:
                    first = not errors and not cancel.is_set()
                    errors.append((k, exc))
                    cancel.set()
                if first:  # the batch has failed: no waiting for the others (they may run for hours)
                    for j, p in enumerate(self.procs[: len(groups)]):
                        if j != k:
                            p.close()

        threads = [threading.Thread(target=one, args=(k,), name=f"gelsweep-sub-batch-{k}") for k in range(len(groups))]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        if errors:
            k, exc = errors[0]
            ids = ", ".join(cases[i].id for i in groups[k])
            reason = str(exc) if isinstance(exc, (EngineError, EngineDied)) else f"{type(exc).__name__}: {exc}"
            kind = EngineDied if isinstance(exc, EngineDied) else EngineError  # a death is retried, a verdict is not
            raise kind(f"sub-batch {k + 1}/{len(groups)} (cases {ids}) failed: {reason}") from exc
        return results

    def run_diagnosis(self, runner: str, job: dict, device: str, progress: Callable[[float, str], None]) -> Any:
        return self.procs[0].run_diagnosis(runner, job, device, progress)

    def close(self) -> None:
        self._cancel.set()  # sub-batches of a running batch that have not started their child yet stay unstarted
        for p in self.procs:
            p.close()
