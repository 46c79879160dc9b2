"""The worker: claim a batch of compatible queued cases, run it as one engine batch, store results.

A cycle that finds no case to claim takes one queued diagnosis instead (cases first: a
diagnosis runs for many batches' time), runs it the same way (lease, heartbeat, progress in
its row, engine child process) and stores its result and report files.

The store-side steps (claim, cache, heartbeat, write) are in claims.py; this module runs
the loop, the heartbeat thread and the engine (in a child process by default).
"""

from __future__ import annotations

import logging
import threading
import time
import traceback
from dataclasses import dataclass, field
from typing import cast

from gelsweep.db import Database
from gelsweep.db.models import Case, Diagnosis, Study

from .claims import (
    claim_batch,
    claim_diagnosis,
    diagnosis_heartbeat,
    fail_batch,
    fail_diagnosis,
    heartbeat,
    release,
    release_diagnosis,
    requeue_expired,
    requeue_expired_diagnoses,
    requeue_orphan_diagnoses,
    requeue_orphans,
    retry_or_fail,
    retry_or_fail_diagnosis,
    serve_from_cache,
    write_diagnosis,
    write_results,
)
from .engine_process import EngineDied, EngineError
from .registry import Registry
from .settings import Settings
from .snapshots import SnapshotStore, every_of

__all__ = ["Worker", "WorkerStats"]

log = logging.getLogger("gelsweep.worker")


def _reason(exc: Exception) -> str:
    """``"Type: message"``; an error from the engine child already reads so (not "RuntimeError: Type: ...")."""
    return str(exc) if isinstance(exc, (EngineError, EngineDied)) else f"{type(exc).__name__}: {exc}"


@dataclass
class WorkerStats:
    """Counters since start: engine batches run, cases simulated and cases served from the store."""

    engine_runs: int = 0
    cases_simulated: int = 0
    cases_cached: int = 0
    cases_failed: int = 0
    requeued: int = 0
    diagnoses_done: int = 0
    diagnoses_failed: int = 0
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
    diagnosis_runner: str = "gelsweep.api.diagnosis:execute"
    """``module:function`` run for a diagnosis (in the engine child process when there is one)."""

    def __post_init__(self):
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._engine = None
        self.snapshots = SnapshotStore.from_settings(self.settings)
        if self.settings.engine_process:
            from .engine_process import EnginePool

            self._engine = EnginePool(self.settings.engine_jobs)  # Settings allow > 1 on the cpu device only

    def run_once(self) -> bool:
        """One cycle; True if a batch (or, with no case queued, a diagnosis) was claimed."""
        s = self.settings
        with self.db.session() as session:
            self.stats.requeued += requeue_expired(session, s.lease_s, s.max_attempts)
            self.stats.requeued += requeue_expired_diagnoses(session, s.lease_s, s.max_attempts)
            cases = claim_batch(session, s.worker_id, s.batch_size)
            if not cases:
                diagnosis = claim_diagnosis(session, s.worker_id, s.device) if s.worker_diagnoses else None
                if diagnosis is None:
                    return False
            else:
                token = cast(str, cases[0].claim_token)  # a claimed row carries its token
                every = self._snapshot_intervals(session, cases)
                todo = serve_from_cache(
                    session,
                    cases,
                    token,
                    self.snapshots,
                    frozenset(c.id for c in cases if every[c.id]),
                )
                self.stats.cases_cached += len(cases) - len(todo)
                todo, inputs = self._prepare(session, todo, token)
                todo = self._one_interval(session, todo, every, token)
        if not cases:
            self._run_diagnosis(diagnosis)  # type: ignore[arg-type]  # claimed when no case was
        elif todo:
            self._run(todo, token, inputs, every[todo[0].id])
        return True

    def _snapshot_intervals(self, session, cases: list[Case]) -> dict[str, int]:
        """Case id → the snapshot interval its study asks for [curve samples]; 0: none."""
        studies = {sid: session.get(Study, sid) for sid in {c.study_id for c in cases}}
        by_study = {sid: every_of(st.spec if st is not None else None) for sid, st in studies.items()}  # None: deleted
        return {c.id: by_study[c.study_id] for c in cases}

    def _one_interval(self, session, cases: list[Case], every: dict[str, int], token: str) -> list[Case]:
        """The cases that share the first case's interval (an engine batch takes one); the others go back.

        The batch key holds the interval, so a claimed batch has one already; this keeps a store
        written otherwise (by hand, or an older version) from giving cases the wrong snapshots."""
        if not cases:
            return cases
        first = every[cases[0].id]
        other = [c for c in cases if every[c.id] != first]
        if other:
            release(session, other, token)
        return [c for c in cases if every[c.id] == first]

    def _prepare(self, session, cases: list[Case], token: str) -> tuple[list[Case], dict[str, dict]]:
        """The cases to run now and their engine inputs (packing texts stored with their studies).

        A case whose packing is not stored fails (the engine is never given a path from the
        store); cases beyond the memory budget go back to the queue for the next batch, and a
        case alone over it fails, naming the budget.
        """
        from gelsweep.engine.genesis import BYTES_PER_PARTICLE, memory_bytes, parse_packing
        from gelsweep.engine.params import ParamError

        from .packings import stored_text

        specs, inputs, keep, bad, counts = {}, {}, [], [], []
        for c in cases:
            label = c.params.get("packing") if isinstance(c.params.get("packing"), str) else ""
            if label:
                if c.study_id not in specs:
                    specs[c.study_id] = session.get(Study, c.study_id).spec or {}
                text = stored_text(specs[c.study_id], label)
                if text is None:
                    bad.append(
                        (
                            c,
                            "packing: its content is not stored with the study (a packing is uploaded with "
                            "the study or named from the server's packing folder; paths are not read)",
                        )
                    )
                    continue
                try:
                    n = len(parse_packing(text)[0])
                except ParamError as e:  # checked at submission; a store edited by hand may still hold one
                    bad.append((c, str(e)))
                    continue
                inputs[c.id] = {"packing": text}
            else:
                try:
                    n = int(self.registry.get(c.scenario).implied_particles(dict(c.params)))
                except Exception:  # an unknown scenario fails in the engine, with its own reason
                    n = 0
            keep.append(c)
            counts.append(n)
        budget, used = self.settings.worker_memory_bytes, 0
        run: list = []
        for c, n in zip(keep, counts):
            need = memory_bytes(n)
            if need > budget:
                bad.append(
                    (
                        c,
                        f"needs about {need / 2**30:.1f} GiB ({n} particles at {BYTES_PER_PARTICLE} bytes), over "
                        f"this worker's memory budget of {budget / 2**30:.1f} GiB (GELSWEEP_WORKER_MEMORY_BYTES)",
                    )
                )
            elif run and used + need > budget:
                break
            else:
                run.append(c)
                used += need
        later = [c for c in keep if c not in run and all(c is not b for b, _ in bad)]
        if later:
            release(session, later, token)
            log.info("memory budget: %d cases back to the queue for a later batch", len(later))
        for c, why in bad:
            fail_batch(session, [c], token, why)
            self.stats.cases_failed += 1
            self.stats.last_error = why
        return run, inputs

    def _run(
        self, cases: list[Case], token: str, inputs: dict[str, dict] | None = None, snapshot_every: int = 0
    ) -> None:
        from gelsweep.engine import snapshots
        from gelsweep.engine.scenarios import Case as EngineCase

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
            batch = [
                EngineCase(id=c.id, params=dict(c.params), seed=c.seed, inputs=(inputs or {}).get(c.id, {}))
                for c in cases
            ]
            log.info("running %d %s cases on %s", len(batch), name, self.settings.device)
            report = lambda f, msg="": progress.__setitem__("f", float(f))  # noqa: E731
            request = None
            if snapshot_every:
                request = snapshots.SnapshotRequest(snapshot_every, self.snapshots.incoming(token))
            if self._engine is not None:
                extra = {} if request is None else {"snapshots": request}
                results = self._engine.run(name, batch, self.settings.device, report, **extra)
            else:
                with snapshots.recording(request):
                    results = self.registry.get(name).run(batch, device=self.settings.device, progress=report)
            error = None
        except Exception as exc:
            results, error, died = None, _reason(exc), isinstance(exc, EngineDied)
            if not self._stop.is_set() and not progress.get("abandoned"):
                log.error("batch failed: %s\n%s", error, traceback.format_exc())
        else:
            died = False
        finally:
            done.set()
            beat.join()
            self.stats.busy = False
        wall = time.perf_counter() - t0
        self.stats.engine_runs += 1
        try:
            with self.db.session() as session:
                if results is None and self._stop.is_set():  # shut down mid-batch: not the cases' fault
                    release(session, cases, token)
                    log.info("released %d cases back to the queue on shutdown", len(cases))
                elif results is None and progress.get(
                    "abandoned"
                ):  # stopped by _abandon: nothing of it is ours to write
                    log.info("batch %s stopped: its cases were cancelled, deleted or re-leased", token)
                elif results is None and died:  # not the cases' verdict: they run again, as after a lost lease
                    again, failed = retry_or_fail(session, cases, token, error, self.settings.max_attempts)  # type: ignore[arg-type]  # set on every failure path
                    self.stats.requeued += again
                    self.stats.cases_failed += failed
                    self.stats.last_error = error
                    log.warning(
                        "engine process died: %d cases queued again, %d failed after %d attempts",
                        again,
                        failed,
                        self.settings.max_attempts,
                    )
                elif results is None:
                    fail_batch(session, cases, token, error)  # type: ignore[arg-type]  # set on every failure path
                    self.stats.cases_failed += len(cases)
                    self.stats.last_error = error
                else:
                    self._write(session, cases, results, token, wall, snapshot_every)
                    self.stats.cases_simulated += len(cases)
                    self.stats.cases_failed += sum(r.status != "done" for r in results)
        finally:  # the batch's folder, whatever became of its results
            if snapshot_every:
                self.snapshots.discard_incoming(token)

    def _write(self, session, cases: list[Case], results, token: str, wall: float, snapshot_every: int) -> None:
        """Store the results; with snapshots, each case's zip first (a done case never lacks it),
        removed again for a case whose lease was lost (cancelled, deleted, re-leased)."""
        from gelsweep.engine.snapshots import case_folder

        if snapshot_every:
            folder = self.snapshots.incoming(token)
            got = {r.id for r in results}
            for c in cases:
                if c.id in got:
                    try:
                        self.snapshots.keep(c.study_id, c.id, case_folder(folder, c.id))
                    except OSError as exc:  # a full disk loses the files, not the result
                        log.error("case %s: snapshots not kept: %s", c.id, exc)
        written = write_results(session, cases, results, token, wall)
        if snapshot_every:
            for c in cases:
                if c.id not in written:
                    self.snapshots.remove(c.study_id, c.id)

    def _run_diagnosis(self, d: Diagnosis) -> None:
        token = cast(str, d.claim_token)  # a claimed row carries its token
        if self._stop.is_set():  # stopped between the claim and the run: give it back unrun
            with self.db.session() as session:
                release_diagnosis(session, d.id, token)
            log.info("released diagnosis %s back to the queue on shutdown", d.id)
            return
        progress = {"f": 0.0, "msg": "starting"}
        done = threading.Event()
        beat = threading.Thread(
            target=self._beat, args=(token, progress, done, diagnosis_heartbeat), daemon=True, name="gelsweep-heartbeat"
        )
        beat.start()
        job = {
            "format": d.measured_format,
            "text": d.measured_text,
            "source": d.measured_source,
            "options": dict(d.options),
        }

        def report(f, msg=""):
            progress["f"], progress["msg"] = float(f), str(msg or progress["msg"])

        t0 = time.perf_counter()
        self.stats.busy = True
        try:
            log.info("running diagnosis %s on %s", d.id, self.settings.device)
            if self._engine is not None:
                out = self._engine.run_diagnosis(self.diagnosis_runner, job, self.settings.device, report)
            else:
                from .diagnosis import resolve

                out = resolve(self.diagnosis_runner)(job, device=self.settings.device, progress=report)
            result, files, report_error = out
            error = None
        except Exception as exc:
            result, error, died = None, _reason(exc), isinstance(exc, EngineDied)
            if not self._stop.is_set():
                log.error("diagnosis %s failed: %s\n%s", d.id, error, traceback.format_exc())
        else:
            died = False
        finally:
            done.set()
            beat.join()
            self.stats.busy = False
        wall = time.perf_counter() - t0
        with self.db.session() as session:
            if result is None and self._stop.is_set():  # shut down mid-run: not the diagnosis' fault
                release_diagnosis(session, d.id, token)
                log.info("released diagnosis %s back to the queue on shutdown", d.id)
            elif result is None and died:  # as for cases: run again under the attempt limit
                if retry_or_fail_diagnosis(session, d.id, token, error, self.settings.max_attempts, wall):  # type: ignore[arg-type]  # set on every failure path
                    self.stats.requeued += 1
                else:
                    self.stats.diagnoses_failed += 1
                self.stats.last_error = error
            elif result is None:
                fail_diagnosis(session, d.id, token, error, wall)  # type: ignore[arg-type]  # set on every failure path
                self.stats.diagnoses_failed += 1
                self.stats.last_error = error
            elif write_diagnosis(session, d.id, token, result, files, report_error, wall):
                self.stats.diagnoses_done += 1
            else:
                log.warning("diagnosis %s finished after its lease was lost; result dropped", d.id)

    def _beat(self, token: str, progress: dict, done: threading.Event, write=None) -> None:
        while not done.wait(self.settings.heartbeat_s):
            try:
                with self.db.session() as session:
                    if write is None:
                        if heartbeat(session, token, progress["f"]) == 0:
                            self._abandon(token, progress)
                    else:
                        write(session, token, progress["f"], progress["msg"])
            except Exception:  # a busy store must not kill the batch; the next beat retries
                log.exception("heartbeat failed")

    def _abandon(self, token: str, progress: dict) -> None:
        """No case of the running batch is this worker's any more (its study was cancelled or deleted,
        or its lease went to another worker): stop the engine processes rather than finish a batch
        whose results would be dropped. They start again with the next batch. An in-thread engine
        (engine_process off) cannot be stopped; its results are dropped when it ends."""
        if self._engine is not None and not progress.get("abandoned"):
            progress["abandoned"] = True
            log.info(
                "batch %s: none of its cases is ours any more (cancelled, deleted or re-leased): stopping it", token
            )
            self._engine.close()

    def loop(self) -> None:
        if self._thread is None:  # run in the foreground (`gelsweep worker`)
            self._requeue_orphans()
        while not self._stop.is_set():
            try:
                if not self.run_once():
                    self._stop.wait(self.settings.poll_s)
            except Exception as exc:
                self.stats.last_error = f"{type(exc).__name__}: {exc}"
                log.exception("worker cycle failed")
                self._stop.wait(self.settings.poll_s)

    def _requeue_orphans(self) -> None:
        with self.db.session() as session:
            self.stats.requeued += requeue_orphans(session, self.settings.worker_id)
            self.stats.requeued += requeue_orphan_diagnoses(session, self.settings.worker_id)

    def start(self) -> None:
        self._requeue_orphans()
        self._thread = threading.Thread(target=self.loop, daemon=True, name="gelsweep-worker")
        self._thread.start()

    def stop(self, timeout: float | None = 10.0) -> None:
        self._stop.set()
        if self._engine is not None:
            self._engine.close()  # a batch in flight is abandoned; its lease expires and it runs again
        if self._thread is not None:
            self._thread.join(timeout)
