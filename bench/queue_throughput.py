"""Throughput of the work queue itself on PostgreSQL: claims and cases per second, no simulation.

Starts a throwaway PostgreSQL cluster (tests/db/pg_cluster.py: unix socket only, no TCP),
then for 1, 2 and 4 worker processes in turn (tests/db/pg_worker.py: the real Worker loop,
a fake scenario that does no simulation; batch sleep 0 here) it resets the schema, starts
the workers, waits until they are connected, submits a fresh study of N trivial cases
through the API and times it until every case is done. Each claim is one batch of up to
``--batch-size`` cases (claim, cache lookup, heartbeat, result write, study refresh).

Rates are over the span from the study's first claim to its last result write (from the
cases' ``started_at``/``finished_at``); ``wall_s`` (submit returned to all done, polled) is
reported too. Each worker count runs ``--repeats`` fresh studies; the median is reported.

    python bench/queue_throughput.py [--cases 1000] [--batch-size 10] [--workers 1,2,4] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests" / "db"), str(ROOT / "tests" / "api")]

from pg_cluster import Cluster, available  # noqa: E402


def reset_schema(url: str):
    from sqlalchemy import text

    from gelsweep.db import Database

    d = Database(url, apply_migrations=False)
    with d.engine.begin() as c:
        c.execute(text("DROP SCHEMA public CASCADE; CREATE SCHEMA public"))
    d.dispose()
    return Database(url)  # applies the migrations


def connections(db) -> int:
    from sqlalchemy import text

    with db.engine.connect() as c:
        return c.execute(
            text(
                "SELECT count(*) FROM pg_stat_activity WHERE backend_type = 'client backend' "
                "AND pid <> pg_backend_pid()"
            )
        ).scalar()


def submit(url: str, n: int) -> str:
    from fake_scenario import FakeScenario
    from fastapi.testclient import TestClient

    from gelsweep.api.main import create_app
    from gelsweep.api.registry import Registry
    from gelsweep.api.settings import Settings

    app = create_app(
        Settings(database_url=url, worker=False, max_cases=max(10_000, n)), Registry({"fake": FakeScenario()})
    )
    with TestClient(app) as client:
        r = client.post("/studies", json={"scenario": "fake", "sweep": {"cor": {"start": 0.01, "stop": 1, "num": n}}})
        if r.status_code != 202:
            raise RuntimeError(r.text)
        return r.json()["id"]


def counts(db, sid) -> dict[str, int]:
    from sqlalchemy import func, select

    from gelsweep.db.models import Case

    with db.session() as s:
        return dict(
            s.execute(select(Case.status, func.count()).where(Case.study_id == sid).group_by(Case.status)).all()
        )


def span_s(db, sid) -> float:
    from sqlalchemy import func, select

    from gelsweep.db.models import Case

    with db.session() as s:
        t0, t1 = s.execute(
            select(func.min(Case.started_at), func.max(Case.finished_at)).where(Case.study_id == sid)
        ).one()
    return (t1 - t0).total_seconds()


def one_run(url: str, k: int, n: int, batch: int, tmp: Path, timeout_s: float) -> dict:
    tmp.mkdir(parents=True, exist_ok=True)
    db = reset_schema(url)
    base = connections(db)
    env = {**os.environ, "GELSWEEP_BATCH_SIZE": str(batch), "GELSWEEP_LEASE_S": "30"}
    procs, logs = [], []
    try:
        for i in range(k):
            log = tmp / f"w{k}-{i}.runs"
            out = open(tmp / f"w{k}-{i}.out", "wb")
            procs.append(
                subprocess.Popen(
                    [
                        sys.executable,
                        str(ROOT / "tests" / "db" / "pg_worker.py"),
                        url,
                        f"bench{k}-{i}",
                        str(log),
                        "0",
                        "0",
                    ],
                    stdout=out,
                    stderr=subprocess.STDOUT,
                    env=env,
                )
            )
            logs.append(log)
        t = time.monotonic()
        while connections(db) < base + k:  # every worker has imported and connected (requeue_orphans)
            if time.monotonic() - t > 60 or any(p.poll() is not None for p in procs):
                raise RuntimeError(f"workers did not come up; see {tmp}")
            time.sleep(0.1)
        time.sleep(0.5)
        sid = submit(url, n)
        t0 = time.monotonic()
        while (c := counts(db, sid)).get("done", 0) + c.get("failed", 0) < n:
            if time.monotonic() - t0 > timeout_s:
                raise RuntimeError(f"{k} workers: not done after {timeout_s} s: {c}")
            time.sleep(0.05)
        wall = time.monotonic() - t0
    finally:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in procs:
            try:
                p.wait(15)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(5)
    c = counts(db, sid)
    span = span_s(db, sid)
    db.dispose()
    per_worker = []
    for log in logs:
        lines = log.read_text().splitlines() if log.exists() else []
        per_worker.append(sum(line.startswith("start ") for line in lines))
    claims = sum(per_worker)
    return dict(
        workers=k,
        cases=n,
        done=c.get("done", 0),
        failed=c.get("failed", 0),
        claims=claims,
        claims_per_worker=per_worker,
        span_s=round(span, 3),
        wall_s=round(wall, 3),
        claims_per_s=round(claims / span, 1),
        cases_per_s=round(n / span, 1),
        cases_per_s_wall=round(n / wall, 1),
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", type=int, default=1000)
    ap.add_argument("--batch-size", type=int, default=10)
    ap.add_argument("--workers", default="1,2,4")
    ap.add_argument("--repeats", type=int, default=3, help="fresh studies per worker count; the median is reported")
    ap.add_argument("--timeout", type=float, default=60.0, help="per run [s]")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "queue_throughput.json"))
    a = ap.parse_args()
    why = available()
    if why:
        sys.exit(f"no PostgreSQL here: {why}")
    cluster = Cluster()
    url = cluster.start()
    runs = []
    try:
        with tempfile.TemporaryDirectory(prefix="gelsweep-qbench-") as tmp:
            for k in (int(x) for x in a.workers.split(",")):
                reps = []
                for i in range(a.repeats):
                    r = one_run(url, k, a.cases, a.batch_size, Path(tmp) / f"{k}-{i}", a.timeout)
                    reps.append(r)
                    print(
                        f"{k} worker(s) #{i + 1}: {r['claims']} claims, {r['claims_per_s']} claims/s, "
                        f"{r['cases_per_s']} cases/s ({r['span_s']} s first claim to last write; "
                        f"{r['cases_per_s_wall']} cases/s by wall clock)",
                        flush=True,
                    )
                med = sorted(reps, key=lambda r: r["cases_per_s"])[len(reps) // 2]
                runs.append(
                    dict(
                        workers=k,
                        claims_per_s=med["claims_per_s"],
                        cases_per_s=med["cases_per_s"],
                        min_cases_per_s=min(r["cases_per_s"] for r in reps),
                        max_cases_per_s=max(r["cases_per_s"] for r in reps),
                        repeats=reps,
                    )
                )
                print(
                    f"{k} worker(s), median of {len(reps)}: {med['claims_per_s']} claims/s, {med['cases_per_s']} cases/s",
                    flush=True,
                )
    finally:
        cluster.stop()
    server = "external (GELSWEEP_TEST_POSTGRES_URL)" if os.environ.get("GELSWEEP_TEST_POSTGRES_URL") else None
    if server is None:
        from pg_cluster import _bin

        server = subprocess.run([_bin("postgres"), "--version"], capture_output=True, text=True).stdout.strip()
    doc = dict(
        benchmark="queue_throughput",
        batch_size=a.batch_size,
        cases_per_study=a.cases,
        repeats=a.repeats,
        rates="over first claim to last result write; median of the repeats by cases/s",
        scenario="fake (no simulation, batch sleep 0)",
        postgres=server,
        fsync="off",
        machine=dict(cpus=os.cpu_count(), platform=platform.platform(), python=platform.python_version()),
        command=" ".join(["python", "bench/queue_throughput.py", *sys.argv[1:]]),
        runs=runs,
    )
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(doc, indent=2) + "\n")
    print(json.dumps(doc, indent=2))


if __name__ == "__main__":
    main()
