"""`gelsweep run SPEC.yaml` (the spec `gelsweep submit` sends), --dry-run, and --resume after a kill."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from click.testing import CliRunner

from gelsweep.engine.cli import EXIT_BAD_INPUT, main

ROOT = Path(__file__).resolve().parents[2]
# CPU-sized compression cases (~60 discs, a few seconds each)
SPEC = """\
scenario: compression
base: {width: 4.0e-3, height: 3.0e-3, platen_speed: 2.0e-3, max_strain: 0.03, strain_increment: 2.0e-3}
sweep:
  cor: [0.3, 0.6, 0.9]
seeds: 2
"""


def _spec(tmp_path) -> Path:
    p = tmp_path / "spec.yaml"
    p.write_text(SPEC)
    return p


def _summary(out: Path) -> list[dict]:
    return json.loads((out / "summary.json").read_text())["cases"]


def _same_results(a: list[dict], b: list[dict]) -> None:
    # batch invariance: everything but the batch's own size and wall time is bit-identical
    varies = {"wall_time_s", "batch_wall_time_s", "batch_size"}
    assert [c["id"] for c in a] == [c["id"] for c in b]
    for x, y in zip(a, b):
        assert (x["params"], x["seed"], x["status"]) == (y["params"], y["seed"], y["status"])
        assert {k: v for k, v in x["metrics"].items() if k not in varies} == {
            k: v for k, v in y["metrics"].items() if k not in varies
        }, x["id"]


def test_spec_runs_as_the_service_expands_it(tmp_path):
    from gelsweep.api.spec import StudySpec, expand
    from gelsweep.engine import scenarios

    r = CliRunner().invoke(main, ["run", str(_spec(tmp_path)), "--quiet", "--out", str(tmp_path / "out")])
    assert r.exit_code == 0, r.output
    cases = _summary(tmp_path / "out")
    import yaml

    service = expand(StudySpec.model_validate(yaml.safe_load(SPEC)), scenarios.get("compression"), 100)
    assert [(c["params"], c["seed"]) for c in cases] == [(c.params, c.seed) for c in service]
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["swept"] == ["cor"]


def test_every_example_spec_dry_runs(tmp_path):
    for path in sorted((ROOT / "examples").glob("*.yaml")):
        r = CliRunner().invoke(main, ["run", str(path), "--dry-run"])
        assert r.exit_code == 0, (path, r.output)
        assert "particle-steps" in r.output and "case(s)" in r.output


def test_dry_run_lists_cases_with_particles_and_runs_nothing(tmp_path):
    out = tmp_path / "out"
    r = CliRunner().invoke(main, ["run", str(_spec(tmp_path)), "--dry-run", "--out", str(out)])
    assert r.exit_code == 0, r.output
    lines = r.output.splitlines()
    rows = [ln.split() for ln in lines if ln[:4].isdigit()]
    assert [row[0] for row in rows] == [f"{k:04d}" for k in range(6)]
    # N = 4A(1-n)/(π<d²>), <d²> = 4r²(1+s²/3): 4 mm × 3 mm, n 0.35, r 0.2 mm, s 0.2 → 61 discs
    assert {row[2] for row in rows} == {"61"}
    assert all(int(row[3]) > 0 for row in rows) and [row[4] for row in rows] == [
        "0.3",
        "0.3",
        "0.6",
        "0.6",
        "0.9",
        "0.9",
    ]
    assert "s on cpu" in lines[-1]
    assert not out.exists()


def test_spec_with_a_bad_value_names_its_path(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text(SPEC.replace("0.6", "1.6"))
    r = CliRunner().invoke(main, ["run", str(p), "--dry-run"])
    assert r.exit_code == EXIT_BAD_INPUT and "spec sweep.cor.1" in r.output, r.output
    r = CliRunner().invoke(main, ["run", str(_spec(tmp_path)), "--sweep", "cor=0.1", "--dry-run"])
    assert r.exit_code == EXIT_BAD_INPUT and "parameter sweep" in r.output, r.output


def _start_and_stop(cmd, env, journal: Path, sig) -> subprocess.Popen:
    """Start ``cmd``, send ``sig`` once its first case is in the journal; returns the ended process."""
    # a shell without job control starts background jobs with SIGINT ignored, and a child
    # inherits that: the run is given Ctrl-C's default, as a terminal's foreground job has
    proc = subprocess.Popen(
        cmd,
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        if journal.exists() and journal.read_text().count("\n") >= 1:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the run ended before it could be stopped: " + proc.stderr.read().decode()
    proc.send_signal(sig)
    proc.wait(timeout=120)
    return proc


def test_resume_after_a_kill_has_every_case_exactly_once(tmp_path):
    spec, out, ref = _spec(tmp_path), tmp_path / "out", tmp_path / "ref"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "gelsweep.engine.cli", "run", str(spec), "--chunk", "1", "--quiet", "--out", str(out)]
    journal = out / "cases.jsonl"
    _start_and_stop(cmd, env, journal, signal.SIGKILL)
    done_before = [json.loads(ln)["id"] for ln in journal.read_text().splitlines()]
    assert 1 <= len(done_before) < 6 and not (out / "summary.json").exists()
    r = subprocess.run(cmd + ["--resume"], cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert f"({len(done_before)} kept from" in r.stderr
    ids = [json.loads(ln)["id"] for ln in journal.read_text().splitlines()]
    assert sorted(ids) == [f"{k:04d}" for k in range(6)], ids  # each case once: none rerun, none lost
    resumed = _summary(out)
    assert [c["id"] for c in resumed] == [f"{k:04d}" for k in range(6)]
    # and the same results as one uninterrupted batch of all six
    r = CliRunner().invoke(main, ["run", str(spec), "--chunk", "6", "--quiet", "--out", str(ref)])
    assert r.exit_code == 0, r.output
    _same_results(resumed, _summary(ref))


def test_resume_refuses_a_folder_of_other_inputs(tmp_path):
    out = tmp_path / "out"
    r = CliRunner().invoke(main, ["run", "collision", "--sweep", "cor=0.5,0.9", "--quiet", "--out", str(out)])
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(
        main, ["run", "collision", "--sweep", "cor=0.4,0.9", "--quiet", "--resume", "--out", str(out)]
    )
    assert r.exit_code == EXIT_BAD_INPUT and "parameter resume: case 0000" in r.output, r.output
    r = CliRunner().invoke(
        main, ["run", "collision", "--sweep", "cor=0.5,0.9,0.7", "--quiet", "--resume", "--out", str(out)]
    )
    assert r.exit_code == 0 and "(2 kept from" in r.output, r.output
    assert [c["params"]["cor"] for c in _summary(out)] == [0.5, 0.9, 0.7]


def test_resume_past_a_line_cut_short(tmp_path):
    out = tmp_path / "out"
    r = CliRunner().invoke(
        main, ["run", "collision", "--sweep", "cor=0.5,0.9,0.7", "--chunk", "1", "--quiet", "--out", str(out)]
    )
    assert r.exit_code == 0, r.output
    lines = (out / "cases.jsonl").read_text().splitlines()
    (out / "cases.jsonl").write_text(lines[0] + "\n" + lines[1][: len(lines[1]) // 2])  # killed while writing case 0001
    r = CliRunner().invoke(
        main,
        ["run", "collision", "--sweep", "cor=0.5,0.9,0.7", "--chunk", "1", "--quiet", "--resume", "--out", str(out)],
    )
    assert r.exit_code == 0 and "(1 kept from" in r.output, r.output
    ids = [json.loads(ln)["id"] for ln in (out / "cases.jsonl").read_text().splitlines()]
    assert sorted(ids) == ["0000", "0001", "0002"]


def test_ctrl_c_keeps_the_finished_cases_and_says_how_to_resume(tmp_path):
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [
        sys.executable,
        "-m",
        "gelsweep.engine.cli",
        "run",
        str(_spec(tmp_path)),
        "--chunk",
        "1",
        "--quiet",
        "--out",
        str(out),
    ]
    proc = _start_and_stop(cmd, env, out / "cases.jsonl", signal.SIGINT)
    err = proc.stderr.read().decode()
    assert proc.returncode == 130, err
    kept = (out / "cases.jsonl").read_text().splitlines()
    assert 1 <= len(kept) < 6 and f"interrupted: {len(kept)} of 6 case(s) kept" in err and "--resume" in err


def test_dry_run_shows_a_case_that_cannot_be_built(tmp_path):
    # the first case of a two-case batch (--jobs 2) fails on the host: it is listed with its
    # reason, and the estimate counts the other
    p = tmp_path / "s.yaml"
    p.write_text("scenario: compression\nbase: {width: 4.0e-3, height: 3.0e-3}\nsweep:\n  packing: [nope.csv, '']\n")
    r = CliRunner().invoke(main, ["run", str(p), "--dry-run", "--jobs", "2"])
    assert r.exit_code == 0, r.output
    assert "fails: packing: no such file: nope.csv" in r.output
    assert "0001     0         61" in r.output and r.output.rstrip().endswith("before its step limit)")
