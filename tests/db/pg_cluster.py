"""A throwaway PostgreSQL cluster for tests: unix socket only (no TCP), in a temporary folder.

Uses ``GELSWEEP_TEST_POSTGRES_URL`` when set; otherwise Debian's initdb/pg_ctl (package
postgresql), run as the ``postgres`` user when the tests run as root.
"""

from __future__ import annotations

import glob
import os
import pwd
import shutil
import subprocess
import tempfile
from pathlib import Path


def _bin(name: str) -> str | None:
    found = sorted(glob.glob(f"/usr/lib/postgresql/*/bin/{name}"))
    return found[-1] if found else shutil.which(name)


def available() -> str | None:
    """Why a cluster cannot be had here, or None."""
    if os.environ.get("GELSWEEP_TEST_POSTGRES_URL"):
        return None
    try:
        import psycopg  # noqa: F401
    except ImportError:
        return "psycopg is not installed (pip install -e '.[postgres]')"
    if not (_bin("initdb") and _bin("pg_ctl")):
        return "PostgreSQL's initdb/pg_ctl are not installed (apt-get install postgresql)"
    return None


class Cluster:
    def __init__(self):
        # not under pytest's tmp folders: those are root-only, and the server runs as postgres
        self.root = Path(tempfile.mkdtemp(prefix="gelsweep-pg-"))
        self.data, self.sock = self.root / "data", self.root / "sock"
        self.user = None
        if os.geteuid() == 0:
            self.user = "postgres"

    def _run(self, *cmd: str) -> None:
        full = ["runuser", "-u", self.user, "--", *cmd] if self.user else list(cmd)
        r = subprocess.run(full, capture_output=True, text=True, timeout=60)
        if r.returncode:
            raise RuntimeError(f"{' '.join(cmd)} failed:\n{r.stdout}{r.stderr}")

    def start(self) -> str:
        if os.environ.get("GELSWEEP_TEST_POSTGRES_URL"):
            return os.environ["GELSWEEP_TEST_POSTGRES_URL"]
        self.sock.mkdir(parents=True)
        if self.user:
            uid = pwd.getpwnam(self.user).pw_uid
            for p in (self.root, self.sock):
                os.chown(p, uid, -1)
        self._run(_bin("initdb"), "-D", str(self.data), "-A", "trust", "-U", "gelsweep", "--no-sync")
        self._run(
            _bin("pg_ctl"),
            "-D",
            str(self.data),
            "-w",
            "-l",
            str(self.root / "pg.log"),
            "-o",
            f"-c listen_addresses='' -c unix_socket_directories={self.sock} -c fsync=off",
            "start",
        )
        return f"postgresql+psycopg://gelsweep@/postgres?host={self.sock}"

    def restart(self, down_s: float = 0.0) -> None:
        """Stop the server at once (clients lose their connections), stay down ``down_s``, start it again."""
        import time

        if os.environ.get("GELSWEEP_TEST_POSTGRES_URL"):
            raise RuntimeError("cannot restart an external server (GELSWEEP_TEST_POSTGRES_URL)")
        self._run(_bin("pg_ctl"), "-D", str(self.data), "-m", "immediate", "-w", "stop")
        time.sleep(down_s)
        self._run(
            _bin("pg_ctl"),
            "-D",
            str(self.data),
            "-w",
            "-l",
            str(self.root / "pg.log"),
            "-o",
            f"-c listen_addresses='' -c unix_socket_directories={self.sock} -c fsync=off",
            "start",
        )

    def down(self) -> None:
        """Stop the server at once (clients lose their connections) until :meth:`up`."""
        if os.environ.get("GELSWEEP_TEST_POSTGRES_URL"):
            raise RuntimeError("cannot stop an external server (GELSWEEP_TEST_POSTGRES_URL)")
        self._run(_bin("pg_ctl"), "-D", str(self.data), "-m", "immediate", "-w", "stop")

    def up(self) -> None:
        self._run(
            _bin("pg_ctl"),
            "-D",
            str(self.data),
            "-w",
            "-l",
            str(self.root / "pg.log"),
            "-o",
            f"-c listen_addresses='' -c unix_socket_directories={self.sock} -c fsync=off",
            "start",
        )

    def stop(self) -> None:
        if self.data.exists():
            self._run(_bin("pg_ctl"), "-D", str(self.data), "-m", "immediate", "stop")
        shutil.rmtree(self.root, ignore_errors=True)
