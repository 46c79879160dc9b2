"""A real `serve` process on a free loopback port with a temporary SQLite file, for end-to-end tests."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[2]
COLLISION_SWEEP = {
    "scenario": "collision",
    "name": "e2e collision COR sweep",
    "sweep": {"cor": [0.2, 0.5, 0.8, 1.0]},
    "tags": ["e2e"],
}
# two tiny compression cases (60 particles, 6 mm wide box, 10 mm/s platen): ~10 s as one CPU batch
TINY_COMPRESSION = {
    "scenario": "compression",
    "name": "e2e tiny compression",
    "base": {"particles": 60, "width": 6e-3, "platen_speed": 1e-2, "strain_increment": 5e-3},
    "sweep": {"cor": [0.2, 1.0]},
    "tags": ["e2e"],
}
TIMING = {"wall_time_s", "batch_wall_time_s", "batch_size"}  # metrics that depend on the batch and the clock


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    def __init__(self, db_path: Path, log_path: Path, worker: bool = True, **env):
        self.db_path, self.log_path, self.worker, self.extra_env = db_path, log_path, worker, env
        self.proc: subprocess.Popen | None = None
        self.port = 0

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self, timeout_s: float = 60.0) -> Server:
        self.port = free_port()
        env = {
            **os.environ,
            "DATABASE_URL": f"sqlite:///{self.db_path}",
            "GELSWEEP_HEARTBEAT_S": "0.5",
            "GELSWEEP_POLL_S": "0.2",
            "PYTHONPATH": str(ROOT),
            **self.extra_env,
        }
        cmd = [
            sys.executable,
            "-m",
            "gelsweep.api",
            "serve",
            "--host",
            "127.0.0.1",
            "--port",
            str(self.port),
            "--worker" if self.worker else "--no-worker",
        ]
        self.log = open(self.log_path, "ab")
        self.proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=self.log, stderr=subprocess.STDOUT)
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout_s:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited with {self.proc.returncode}:\n{self.log_path.read_text()}")
            try:
                if httpx.get(self.url + "/health", timeout=1).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        self.stop()
        raise RuntimeError(f"server did not answer in {timeout_s} s:\n{self.log_path.read_text()}")

    def stop(self, sig: int = signal.SIGTERM) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
        self.proc = None
        self.log.close()


def direct_run(scenario: str, cases: list[dict]) -> dict[str, dict]:
    """Run cases (as the service lists them) with the engine in this process: id → metrics."""
    from gelsweep.engine import scenarios

    sc = scenarios.get(scenario)
    out = sc.run([scenarios.Case(c["id"], sc.validate(c["params"]), c["seed"]) for c in cases])
    return {r.id: r for r in out}


def comparable(metrics: dict) -> dict:
    import math

    def norm(v):
        if isinstance(v, float) and not math.isfinite(v):
            return None
        return float(v) if hasattr(v, "item") and not isinstance(v, bool) else v

    return {k: norm(v) for k, v in metrics.items() if k not in TIMING}
