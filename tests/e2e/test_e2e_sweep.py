"""A real server and the real engine: submit, wait, fetch JSON and CSV, compare with a direct engine run."""

import csv
import io
import math
import subprocess
import sys

import httpx
from e2e_support import COLLISION_SWEEP, ROOT, TINY_COMPRESSION, comparable, direct_run


def cases_of(api, sid):
    return api._get(f"/studies/{sid}/cases", limit=1000).json()["data"]


def assert_same_metrics(stored_rows, direct):
    for row in stored_rows:
        want = comparable(direct[row["case_id"]].metrics)
        got = {k: row[k] for k in want}
        assert got == want, row["case_id"]


def test_collision_cor_sweep_equals_a_direct_engine_run(api, collision_study):
    sid = collision_study
    rows = api.results(sid)
    assert [r["cor"] for r in rows] == COLLISION_SWEEP["sweep"]["cor"] and all(r["status"] == "done" for r in rows)
    direct = direct_run("collision", cases_of(api, sid))
    assert_same_metrics(rows, direct)
    for r in rows:  # and the physics is what the sweep asked for
        assert math.isclose(r["measured_cor"], r["cor"], rel_tol=0.02)


def test_csv_matches_json_and_carries_units(api, collision_study):
    table = api.table(collision_study)
    text = api.csv(collision_study)
    reader = list(csv.reader(io.StringIO(text)))
    header, body = reader[0], reader[1:]
    assert header == [c["header"] for c in table["columns"]]
    assert (
        "speed [m/s]" in header
        and "radius_a [m]" in header
        and "angle [deg]" in header
        and "contact_duration_s" in header
    )
    col = header.index("measured_cor [-]")
    assert [float(r[col]) for r in body] == [r["measured_cor"] for r in table["rows"]]


def test_tiny_compression_curves_and_metrics(api, compression_study):
    sid = compression_study
    rows = api.results(sid)
    assert all(r["status"] == "done" and r["modulus_Pa"] > 0 and r["peak_stress_Pa"] > 0 for r in rows)
    assert_same_metrics(rows, direct_run("compression", cases_of(api, sid)))
    curves = api.curves(sid)
    assert set(curves) == {r["case_id"] for r in rows}
    for c in curves.values():
        assert len(c["strain"]) > 5 and max(c["stress_Pa"]) > 0
    text = api.csv(sid, "stress_strain").splitlines()
    assert text[0] == "case_id,strain [-],stress_Pa" and len(text) == 1 + sum(len(c["strain"]) for c in curves.values())


def test_resubmitting_is_served_from_the_store(server, api, collision_study):
    before = httpx.get(server.url + "/health").json()["worker"]
    sid = api.submit(COLLISION_SWEEP)
    assert api.wait(sid, progress=False, poll_s=0.2, timeout_s=60)["status"] == "done"
    after = httpx.get(server.url + "/health").json()["worker"]
    assert after["engine_runs"] == before["engine_runs"] and after["cases_simulated"] == before["cases_simulated"]
    assert after["cases_cached"] == before["cases_cached"] + len(COLLISION_SWEEP["sweep"]["cor"])
    rows, first = api.results(sid), api.results(collision_study)
    assert all(r["cached"] for r in rows)
    assert [r["measured_cor"] for r in rows] == [r["measured_cor"] for r in first]


def test_cli_submit_wait_status_results(server, tmp_path, collision_study):
    spec = tmp_path / "spec.yaml"
    spec.write_text("scenario: collision\nsweep:\n  cor: [0.2, 0.5]\n")

    def run(*a):
        return subprocess.run(
            [sys.executable, "-m", "gelsweep.api", *a, "--url", server.url],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=120,
        )

    sub = run("submit", str(spec), "--wait")
    assert sub.returncode == 0, sub.stderr
    sid = sub.stdout.strip()
    assert '"status": "done"' in run("status", sid).stdout
    out = tmp_path / "r.csv"
    assert run("results", sid, "--csv", str(out)).returncode == 0
    assert out.read_text().startswith("case_id,status,cached,seed,cor [-]")
    bad = tmp_path / "bad.yaml"
    bad.write_text("scenario: collision\nbase: {cor: 1.5}\n")
    rej = run("submit", str(bad))
    assert rej.returncode != 0 and "base.cor" in rej.stderr


def test_rejected_spec_over_http(api):
    r = httpx.post(api.url + "/studies", json={**TINY_COMPRESSION, "base": {"stiffness_ratio": 0}})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "base", "stiffness_ratio"]
