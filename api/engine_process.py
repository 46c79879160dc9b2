"""Run engine batches in a child process, so a busy engine never holds the API's GIL.

The child is started once (spawn), imports the engine, and then runs one batch per
request over a pipe; it reports progress through a shared double. It runs at a lower
priority (nice +5) so that, on a small machine, HTTP requests are served first. A crash
in the child (a segfault in a kernel) fails that batch and the next batch starts a new child.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
from typing import Callable

log = logging.getLogger("gelsweep.engine")


def _serve(conn, progress, nice: int) -> None:  # in the child
    try:
        os.nice(nice)
    except OSError:
        pass
    from engine import scenarios

    def report(fraction: float, message: str = "") -> None:
        progress.value = float(fraction)

    while True:
        try:
            name, cases, device = conn.recv()
        except (EOFError, OSError):
            return  # the parent went away
        try:
            conn.send((True, scenarios.get(name).run(cases, device=device, progress=report)))
        except Exception as exc:  # the batch fails with the reason; the child lives on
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
        if self.proc is None or not self.proc.is_alive():
            self._start()
        proc, conn, shared = self.proc, self.conn, self.progress  # close() may clear them meanwhile
        shared.value = 0.0
        conn.send((scenario, cases, device))
        try:
            while not conn.poll(self.poll_s):
                if not proc.is_alive():
                    raise EOFError
                progress(shared.value, "")
            ok, payload = conn.recv()
        except (EOFError, OSError):
            proc.join(5)
            self.proc = None
            raise RuntimeError(f"engine process died (exit code {proc.exitcode})") from None
        if not ok:
            raise RuntimeError(payload)
        return payload

    def close(self) -> None:
        if self.proc is not None and self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(5)
        self.proc = None
