"""A `gelsweep worker` process for the PostgreSQL tests, with a cheap fake scenario instead of the engine.

    python tests/db/pg_worker.py DATABASE_URL WORKER_ID RUNLOG [BATCH_SLEEP_S] [HANG_AFTER_CLAIM]

Every batch it starts is appended to RUNLOG ("start id id ...", then "done id id ..."), so a test
can tell which cases ran where and how often. With HANG_AFTER_CLAIM=1 the first batch never
finishes (a worker to be killed mid-batch). SIGTERM stops it as `gelsweep worker` does.
"""

from __future__ import annotations

import logging
import os
import signal
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path[:0] = [str(ROOT), str(ROOT / "tests" / "api")]

from fake_scenario import FakeScenario  # noqa: E402

from gelsweep.api.registry import Registry  # noqa: E402
from gelsweep.api.settings import Settings  # noqa: E402
from gelsweep.api.worker import Worker  # noqa: E402
from gelsweep.db import Database  # noqa: E402


class LoggedFake(FakeScenario):
    def __init__(self, log: Path, sleep_s: float, hang: bool):
        super().__init__()
        self.log, self.sleep_s, self.hang = log, sleep_s, hang

    def _write(self, what: str, cases) -> None:
        with open(self.log, "a") as f:
            f.write(f"{what} {' '.join(c.id for c in cases)}\n")
            f.flush()
            os.fsync(f.fileno())

    def run(self, cases, device="cpu", progress=None):
        self._write("start", cases)
        if self.hang:
            time.sleep(3600)
        time.sleep(self.sleep_s)
        out = super().run(cases, device=device, progress=progress)
        self._write("done", cases)
        return out


def main() -> None:
    url, worker_id, log = sys.argv[1], sys.argv[2], Path(sys.argv[3])
    sleep_s = float(sys.argv[4]) if len(sys.argv) > 4 else 0.02
    hang = len(sys.argv) > 5 and sys.argv[5] == "1"
    logging.basicConfig(level=logging.INFO, format=f"%(asctime)s {worker_id} %(levelname)s %(message)s")
    settings = Settings(
        database_url=url,
        worker_id=worker_id,
        engine_process=False,
        batch_size=int(os.environ.get("GELSWEEP_BATCH_SIZE", "10")),
        lease_s=float(os.environ.get("GELSWEEP_LEASE_S", "3")),
        heartbeat_s=0.3,
        poll_s=0.1,
    )
    w = Worker(Database(url), settings, Registry({"fake": LoggedFake(log, sleep_s, hang)}))
    signal.signal(signal.SIGTERM, lambda *_: w.stop(timeout=0))
    w.loop()


if __name__ == "__main__":
    main()
