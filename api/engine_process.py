"""Run engine batches in a child process, so a busy engine never holds the API's GIL.

The child is started once (spawn), imports the engine, and then runs one batch per
request over a pipe; it reports progress through a shared double. It runs at a lower
priority (nice +5) so that, on a small machine, HTTP requests are served first. A crash
in the child (a segfault in a kernel) fails that batch and the next batch starts a new child.

A diagnosis (one long job of many batches) runs in the same child: the parent names the
runner (``api.diagnosis:execute``) and the job; the child sends its progress, fraction and
message, over the pipe before the result.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
import time
from typing import Any, Callable

log = logging.getLogger("gelsweep.engine")


class EngineError(RuntimeError):
    """The child ran the job and it raised; the message is the child's ``"Type: reason"``."""


class _PipeProgress:
    """In the child: progress reports as ``("progress", fraction, message)`` messages, at most every ``every_s``."""

    def __init__(self, conn, every_s: float = 0.1):
        self.conn, self.every_s, self.last = conn, every_s, float("-inf")

    def __call__(self, fraction: float, message: str = "") -> None:
        now = time.monotonic()
        if now - self.last >= self.every_s:
            self.last = now
            self.conn.send(("progress", float(fraction), str(message)[:500]))


def _serve(conn, progress, nice: int) -> None:  # in the child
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
                from engine import scenarios

                _, name, cases, device = message
                out = scenarios.get(name).run(cases, device=device, progress=report)
            conn.send((True, out))
        except Exception as exc:  # the job fails with the reason; the child lives on
            conn.send((False, f"{type(exc).__name__}: {exc}"))


class EngineProcess:
    def __init__(self, nice: int = 5, poll_s: float = 0.2):
        self.ctx = mp.get_context("spawn")
        self.nice, self.poll_s = nice, poll_s
        self.proc = None

    def _start(self) -> None:
        self.conn, child = self.ctx.Pipe()
        self.progress = self.ctx.Value("d", 0.0)
        self.proc = self.ctx.Process(target=_serve, args=(child, self.progress, self.nice), daemon=True,
                                     name="gelsweep-engine")
        self.proc.start()
        child.close()

    def run(self, scenario: str, cases: list, device: str, progress: Callable[[float, str], None]) -> list:
        """One engine batch: the scenario's results, or RuntimeError with the reason."""
        return self._call(("batch", scenario, cases, device), progress, shared_progress=True)

    def run_diagnosis(self, runner: str, job: dict, device: str, progress: Callable[[float, str], None]) -> Any:
        """One diagnosis: what ``runner`` (``module:function``) returns for ``job``, or RuntimeError with the reason."""
        return self._call(("diagnosis", runner, job, device), progress, shared_progress=False)

    def _call(self, message: tuple, progress: Callable[[float, str], None], shared_progress: bool) -> Any:
        if self.proc is None or not self.proc.is_alive():
            self._start()
        proc, conn, shared = self.proc, self.conn, self.progress  # close() may clear them meanwhile
        shared.value = 0.0
        conn.send(message)
        try:
            while True:
                if not conn.poll(self.poll_s):
                    if not proc.is_alive():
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
            proc.join(5)
            self.proc = None
            raise RuntimeError(f"engine process died (exit code {proc.exitcode})") from None
        if not ok:
            raise EngineError(payload)
        return payload

    def close(self) -> None:
        if self.proc is not None and self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(5)
        self.proc = None
