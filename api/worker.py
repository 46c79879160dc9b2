"""The worker: claim a batch of compatible queued cases, run it as one engine batch, store results.

The store-side steps (claim, cache, heartbeat, write) are in claims.py; this module runs
the loop, the heartbeat thread and the engine (in a child process by default).
"""

from __future__ import annotations

import logging
import threading
import time
import traceback
from dataclasses import dataclass, field

from db import Database
from db.models import Case

from .claims import (claim_batch, fail_batch, heartbeat, release, requeue_expired, requeue_orphans,
                     serve_from_cache, write_results)
from .registry import Registry
from .settings import Settings

__all__ = ["Worker", "WorkerStats"]

log = logging.getLogger("gelsweep.worker")


@dataclass
class WorkerStats:
    """Counters since start: engine batches run, cases simulated and cases served from the store."""

    engine_runs: int = 0
    cases_simulated: int = 0
    cases_cached: int = 0
    cases_failed: int = 0
    requeued: int = 0
    last_error: str | None = None
    busy: bool = False

    def as_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass
class Worker:
    """Polls the store and runs batches until :meth:`stop`; ``run_once`` does one claim-run-store cycle."""

    db: Database
    settings: Settings
    registry: Registry = field(default_factory=Registry)
    stats: WorkerStats = field(default_factory=WorkerStats)

    def __post_init__(self):
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._engine = None
        if self.settings.engine_process:
            from .engine_process import EngineProcess

            self._engine = EngineProcess()

    def run_once(self) -> bool:
        """One cycle; True if a batch was claimed."""
        s = self.settings
        with self.db.session() as session:
            self.stats.requeued += requeue_expired(session, s.lease_s, s.max_attempts)
            cases = claim_batch(session, s.worker_id, s.batch_size)
            if not cases:
                return False
            token = cases[0].claim_token
            todo = serve_from_cache(session, cases, token)
            self.stats.cases_cached += len(cases) - len(todo)
        if todo:
            self._run(todo, token)
        return True

    def _run(self, cases: list[Case], token: str) -> None:
        from engine.scenarios import Case as EngineCase

        if self._stop.is_set():  # stopped between the claim and the run: give the batch back unrun
            with self.db.session() as session:
                release(session, cases, token)
            log.info("released %d cases back to the queue on shutdown", len(cases))
            return
        progress = {"f": 0.0}
        done = threading.Event()
        beat = threading.Thread(target=self._beat, args=(token, progress, done), daemon=True, name="gelsweep-heartbeat")
        beat.start()
        t0 = time.perf_counter()
        self.stats.busy = True
        try:
            name = cases[0].scenario
            batch = [EngineCase(id=c.id, params=dict(c.params), seed=c.seed) for c in cases]
            log.info("running %d %s cases on %s", len(batch), name, self.settings.device)
            report = lambda f, msg="": progress.__setitem__("f", float(f))  # noqa: E731
            if self._engine is not None:
                results = self._engine.run(name, batch, self.settings.device, report)
            else:
                results = self.registry.get(name).run(batch, device=self.settings.device, progress=report)
            error = None
        except Exception as exc:
            results, error = None, f"{type(exc).__name__}: {exc}"
            if not self._stop.is_set():
                log.error("batch failed: %s\n%s", error, traceback.format_exc())
        finally:
            done.set()
            beat.join()
            self.stats.busy = False
        wall = time.perf_counter() - t0
        self.stats.engine_runs += 1
        with self.db.session() as session:
            if results is None and self._stop.is_set():  # shut down mid-batch: not the cases' fault
                release(session, cases, token)
                log.info("released %d cases back to the queue on shutdown", len(cases))
            elif results is None:
                fail_batch(session, cases, token, error)
                self.stats.cases_failed += len(cases)
                self.stats.last_error = error
            else:
                write_results(session, cases, results, token, wall)
                self.stats.cases_simulated += len(cases)
                self.stats.cases_failed += sum(r.status != "done" for r in results)

    def _beat(self, token: str, progress: dict, done: threading.Event) -> None:
        while not done.wait(self.settings.heartbeat_s):
            try:
                with self.db.session() as session:
                    heartbeat(session, token, progress["f"])
            except Exception:  # a busy store must not kill the batch; the next beat retries
                log.exception("heartbeat failed")

    def loop(self) -> None:
        if self._thread is None:  # run in the foreground (`gelsweep worker`)
            with self.db.session() as session:
                self.stats.requeued += requeue_orphans(session, self.settings.worker_id)
        while not self._stop.is_set():
            try:
                if not self.run_once():
                    self._stop.wait(self.settings.poll_s)
            except Exception as exc:
                self.stats.last_error = f"{type(exc).__name__}: {exc}"
                log.exception("worker cycle failed")
                self._stop.wait(self.settings.poll_s)

    def start(self) -> None:
        with self.db.session() as session:
            self.stats.requeued += requeue_orphans(session, self.settings.worker_id)
        self._thread = threading.Thread(target=self.loop, daemon=True, name="gelsweep-worker")
        self._thread.start()

    def stop(self, timeout: float | None = 10.0) -> None:
        self._stop.set()
        if self._engine is not None:
            self._engine.close()  # a batch in flight is abandoned; its lease expires and it runs again
        if self._thread is not None:
            self._thread.join(timeout)
