"""API latency under load: 50 concurrent clients read study pages while the worker runs a batch.

Starts `gelsweep serve` (python -m gelsweep.api serve) on a free loopback port with a temporary SQLite
file, submits a CPU-sized compression study so the in-process worker is busy, and has N
clients (asyncio + httpx, loopback only) GET the study JSON, the study page and the case
list in a bounded loop. Prints p50/p95/p99 per route and writes JSON. Target: GET p95 < 50 ms.

    python bench/api_latency.py [--clients 50] [--requests 40] [--out out/api_latency.json]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
BUSY_STUDY = {
    "scenario": "compression",
    "name": "latency bench load",
    "base": {"particles": 150, "platen_speed": 1e-2, "strain_increment": 5e-3},
    "sweep": {"cor": {"start": 0.1, "stop": 1.0, "num": 12}},
    "seeds": 2,
    "tags": ["bench"],
}  # 24 cases: ~40 s of engine work (one CPU core)
DONE_STUDY = {"scenario": "collision", "name": "latency bench done", "sweep": {"cor": [0.2, 0.4, 0.6, 0.8, 1.0]}}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_server(db: Path, log: Path) -> tuple[subprocess.Popen, str]:
    port = free_port()
    env = {**os.environ, "DATABASE_URL": f"sqlite:///{db}", "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "gelsweep.api", "serve", "--host", "127.0.0.1", "--port", str(port)],
        cwd=ROOT,
        env=env,
        stdout=open(log, "wb"),
        stderr=subprocess.STDOUT,
    )
    url = f"http://127.0.0.1:{port}"
    for _ in range(600):
        try:
            if httpx.get(url + "/health", timeout=1).status_code == 200:
                return proc, url
        except httpx.HTTPError:
            time.sleep(0.1)
    proc.kill()
    raise RuntimeError(log.read_text())


def wait_done(url: str, sid: str, timeout_s: float = 300) -> None:
    t0 = time.monotonic()
    while httpx.get(f"{url}/studies/{sid}").json()["status"] not in ("done", "failed"):
        if time.monotonic() - t0 > timeout_s:
            raise TimeoutError(sid)
        time.sleep(0.2)


async def client_loop(
    url: str,
    routes: list[tuple[str, str]],
    n: int,
    think_s: float,
    out: dict[str, list[float]],
    deadline: float,
    start_delay_s: float,
    warmed: asyncio.Barrier,
) -> None:
    """One reader: a warm-up GET (connection opened; counted apart), then, once every reader is
    warm, ``n`` GETs cycling through ``routes`` (label, path), ``think_s`` apart."""
    async with httpx.AsyncClient(base_url=url, timeout=30) as c:
        t0 = time.perf_counter()
        r = await c.get(routes[0][1])
        r.raise_for_status()
        out.setdefault("warm-up (first request of each client)", []).append(time.perf_counter() - t0)
        out.setdefault("warm-up server", []).append(float(r.headers["server-timing"].split("dur=")[1]) / 1000)
        await warmed.wait()
        await asyncio.sleep(start_delay_s)
        for i in range(n):
            if time.monotonic() > deadline:
                return
            label, path = routes[i % len(routes)]
            t0 = time.perf_counter()
            r = await c.get(path)
            dt = time.perf_counter() - t0
            r.raise_for_status()
            out.setdefault(label, []).append(dt)
            out.setdefault("server", []).append(float(r.headers["server-timing"].split("dur=")[1]) / 1000)
            if think_s:
                await asyncio.sleep(think_s)


def pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(round(q * (len(xs) - 1))))]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clients", type=int, default=50)
    ap.add_argument("--requests", type=int, default=20, help="requests per client")
    ap.add_argument(
        "--think-s",
        type=float,
        default=1.0,
        help="pause between a client's requests [s] (a reader polling the page; 0 = saturate the server)",
    )
    ap.add_argument("--max-seconds", type=float, default=60.0, help="stop the load after this long [s]")
    ap.add_argument("--no-load", action="store_true", help="baseline: no batch running during the reads")
    ap.add_argument("--out", default=str(ROOT / "out" / "api_latency.json"))
    args = ap.parse_args()

    tmp = Path(tempfile.mkdtemp(prefix="gelsweep-bench-"))
    proc, url = start_server(tmp / "bench.db", tmp / "server.log")
    try:
        done = httpx.post(url + "/studies", json=DONE_STUDY).json()["id"]
        wait_done(url, done)  # warms the engine (Warp kernels load) and gives a finished study to read
        busy = httpx.post(url + "/studies", json=BUSY_STUDY if not args.no_load else DONE_STUDY).json()["id"]
        while not args.no_load and not httpx.get(url + "/health").json()["worker"]["busy"]:
            time.sleep(0.05)
        routes = [
            ("GET /studies/{id} (running)", f"/studies/{busy}"),
            ("GET /ui/studies/{id} (running)", f"/ui/studies/{busy}"),
            ("GET /studies/{id}/cases", f"/studies/{busy}/cases"),
            ("GET /ui/studies/{id} (done)", f"/ui/studies/{done}"),
            ("GET /studies/{id}/results", f"/studies/{done}/results"),
        ]
        lat: dict[str, list[float]] = {}
        t0 = time.monotonic()
        deadline = t0 + args.max_seconds

        async def run():
            warmed = asyncio.Barrier(args.clients)
            await asyncio.gather(
                *(
                    client_loop(
                        url,
                        routes[k % len(routes) :] + routes[: k % len(routes)],
                        args.requests,
                        args.think_s,
                        lat,
                        deadline,
                        args.think_s * k / args.clients,
                        warmed,
                    )
                    for k in range(args.clients)
                )
            )

        asyncio.run(run())
        wall = time.monotonic() - t0
        worker = httpx.get(url + "/health").json()["worker"]
    finally:
        proc.terminate()
        proc.wait(20)
    warm = lat.pop("warm-up (first request of each client)")
    warm_server = lat.pop("warm-up server")
    server = lat.pop("server")
    every = [x for v in lat.values() for x in v]
    report = {
        "clients": args.clients,
        "think_s": args.think_s,
        "requests": len(every),
        "wall_s": round(wall, 3),
        "throughput_per_s": round(len(every) / wall, 1),
        "worker_busy_at_start": not args.no_load,  # the load starts only once /health reports the worker busy
        "worker_busy_at_end": worker["busy"],
        "get_ms": {
            "p50": round(1000 * pct(every, 0.5), 2),
            "p95": round(1000 * pct(every, 0.95), 2),
            "p99": round(1000 * pct(every, 0.99), 2),
            "mean": round(1000 * statistics.fmean(every), 2),
        },
        "server_side_ms": {"p50": round(1000 * pct(server, 0.5), 2), "p95": round(1000 * pct(server, 0.95), 2)},
        "routes_ms": {
            k: {"n": len(v), "p50": round(1000 * pct(v, 0.5), 2), "p95": round(1000 * pct(v, 0.95), 2)}
            for k, v in lat.items()
        },
        "warm_up_ms": {
            "n": len(warm),
            "p50": round(1000 * pct(warm, 0.5), 2),
            "max": round(1000 * max(warm), 2),
            "in_app_p50": round(1000 * pct(warm_server, 0.5), 2),
            "in_app_max": round(1000 * max(warm_server), 2),
        },
        "target_p95_ms": 50.0,
    }
    report["meets_target"] = report["get_ms"]["p95"] < report["target_p95_ms"]
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(report, indent=1))
    print(
        f"{report['requests']} GETs from {args.clients} clients ({args.think_s} s apart) in {wall:.1f} s "
        f"({report['throughput_per_s']}/s) while the worker ran a batch (still busy at the end: {worker['busy']})"
    )
    print(
        f"GET p50 {report['get_ms']['p50']} ms, p95 {report['get_ms']['p95']} ms, p99 {report['get_ms']['p99']} ms "
        f"(target p95 < 50 ms: {'met' if report['meets_target'] else 'NOT met'})"
    )
    print(
        f"  time inside the app (Server-Timing): p50 {report['server_side_ms']['p50']} ms, p95 {report['server_side_ms']['p95']} ms"
    )
    w = report["warm_up_ms"]
    print(
        f"  (first request of each client, opening its connection, apart: p50 {w['p50']} ms, max {w['max']} ms; "
        f"in the app p50 {w['in_app_p50']} ms, max {w['in_app_max']} ms)"
    )
    for k, v in report["routes_ms"].items():
        print(f"  {k:34s} n={v['n']:4d}  p50 {v['p50']:7.2f} ms  p95 {v['p95']:7.2f} ms")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
