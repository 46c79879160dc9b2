"""`gelsweep` exit codes and one-line errors (docs/results.md): 0 done, 2 bad input, 3 a case failed."""

from __future__ import annotations

import json
import socket

import pytest
from click.testing import CliRunner

from gelsweep.engine.cli import EXIT_BAD_INPUT, EXIT_CASES_FAILED, main

# a CPU-sized compression (~60 discs) whose contacts cannot carry its weight (SPEC erratum 11,
# the seed's eq 2.8): it fails in genesis, within a few thousand steps
FAILING = ["--set", "width=4e-3", "--set", "height=3e-3", "--set", "stiffness_law=seed", "--quiet"]


def _one_line(output: str) -> str:
    lines = [line for line in output.strip().splitlines() if line.strip()]
    assert len(lines) == 1, output
    return lines[0]


def test_run_exits_non_zero_when_every_case_failed(tmp_path):
    r = CliRunner().invoke(main, ["run", "compression", *FAILING, "--sweep", "cor=0.3,0.6", "--out", str(tmp_path)])
    assert r.exit_code == EXIT_CASES_FAILED == 3, r.output
    # the outputs are written all the same, the failures flagged with their reasons
    cases = json.loads((tmp_path / "summary.json").read_text())["cases"]
    assert [c["status"] for c in cases] == ["failed", "failed"] and all("overlap" in c["error"] for c in cases)
    assert "2 failed" in r.output


def test_run_exits_zero_when_every_case_is_done(tmp_path):
    r = CliRunner().invoke(main, ["run", "collision", "--sweep", "cor=0.5,0.9", "--quiet", "--out", str(tmp_path)])
    assert r.exit_code == 0, r.output


def test_bad_parameter_exits_2_in_one_line(tmp_path):
    r = CliRunner().invoke(main, ["run", "collision", "--set", "cor=1.5", "--out", str(tmp_path)])
    assert r.exit_code == EXIT_BAD_INPUT and "parameter cor" in _one_line(r.output)


@pytest.mark.parametrize("command", ["run", "diagnose"])
def test_cuda_without_a_gpu_is_one_line(command, tmp_path, monkeypatch):
    import warp as wp

    monkeypatch.setattr(wp, "is_cuda_available", lambda: False)  # whatever this machine has
    measured = tmp_path / "m.csv"
    measured.write_text("strain [-],stress [Pa]\n0.01,1\n0.02,2\n0.03,3\n0.04,4\n")
    args = (
        ["run", "collision"] if command == "run" else ["diagnose", str(measured), "--samples", "2", "--iterations", "1"]
    )
    r = CliRunner().invoke(main, [*args, "--device", "cuda", "--quiet", "--out", str(tmp_path / "out")])
    assert r.exit_code == EXIT_BAD_INPUT, r.output
    assert "device" in _one_line(r.output) and "CUDA" in r.output
    assert not (tmp_path / "out").exists()  # stopped before any work


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_submit_of_malformed_yaml_is_one_line(tmp_path):
    gelsweep = pytest.importorskip("gelsweep.api.console").main  # the service's commands are the service's
    spec = tmp_path / "bad.yaml"
    spec.write_text("scenario: compression\nsweep: {cor: [0.2,\n")
    r = CliRunner().invoke(gelsweep, ["submit", str(spec), "--url", f"http://127.0.0.1:{_closed_port()}"])
    assert r.exit_code == 1 and "not valid YAML" in _one_line(r.output) and "line" in r.output
    spec.write_text("- a list\n- not a spec\n")
    r = CliRunner().invoke(gelsweep, ["submit", str(spec), "--url", f"http://127.0.0.1:{_closed_port()}"])
    assert r.exit_code == 1 and "mapping" in _one_line(r.output)


@pytest.mark.parametrize("command", ["status", "submit", "results", "submit-diagnosis", "diagnosis-status"])
def test_no_server_is_one_line(command, tmp_path):
    gelsweep = pytest.importorskip("gelsweep.api.console").main
    spec = tmp_path / "ok.yaml"
    spec.write_text("scenario: collision\n")
    measured = tmp_path / "measured.csv"
    measured.write_text("strain [-],stress [Pa]\n0.01,10\n")
    arg = {"submit": spec, "submit-diagnosis": measured}.get(command, "s0123")
    url = f"http://127.0.0.1:{_closed_port()}"
    r = CliRunner().invoke(gelsweep, [command, str(arg), "--url", url])
    assert r.exit_code == 1 and f"no gelsweep service at {url}" in _one_line(r.output)
