"""Validation that refuses nonsense before anything runs: whole numbers, discs that cannot fit
their box, batches over a memory budget, packings parsed without quoting their content."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from gelsweep.engine import scenarios
from gelsweep.engine.params import ParamError

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("value", [1.5, "1.5", "2.55e0", "inf", "nan", "1e400"])
def test_a_whole_number_parameter_refuses_a_fraction(value):
    with pytest.raises(ParamError) as e:
        scenarios.get("compression").validate({"particles": value})
    assert e.value.field == "particles" and "whole number" in e.value.reason


def test_whole_numbers_given_as_text_or_float_are_accepted():
    sc = scenarios.get("compression")
    assert sc.validate({"particles": "100"})["particles"] == 100
    assert sc.validate({"particles": 100.0})["particles"] == 100


# coverage = N <πr²> / A with <πr²> = πr²(1 + s²/3); at r = 0.2 mm, s = 0.2 a 20 mm × 10 mm box:
# 2228 discs cover 142 %, 2400 cover 153 %; a count at 90 % of the hexagonal limit must pass
@pytest.mark.parametrize(
    "name,over,field",
    [
        ("compression", {"particles": 2400}, "particles"),
        ("compression", {"porosity": 0.05}, "porosity"),  # 95 % of the box from the porosity
        ("repose", {"particles": 5000}, "particles"),
        ("extrusion", {"particles": 100000}, "particles"),
    ],
)
def test_discs_that_would_cover_more_than_the_box_are_refused_naming_the_parameters(name, over, field):
    sc = scenarios.get(name)
    with pytest.raises(ParamError) as e:
        sc.validate(over)
    assert e.value.field == field
    assert "% of the" in e.value.reason and "radius" in e.value.reason


def test_a_count_below_the_densest_packing_passes():
    import math

    from gelsweep.engine.genesis import DENSEST_DISC_PACKING

    area, r, s = 20e-3 * 10e-3, 0.2e-3, 0.2
    n = int(0.9 * DENSEST_DISC_PACKING * area / (math.pi * r * r * (1 + s * s / 3)))
    assert scenarios.get("compression").validate({"particles": n})["particles"] == n


def test_a_batch_over_the_memory_budget_is_refused():
    from gelsweep.engine.genesis import BYTES_PER_PARTICLE, check_batch_memory

    check_batch_memory([1000, 1000], {"particles": 1000}, 2000 * BYTES_PER_PARTICLE, "the budget")
    with pytest.raises(ParamError) as e:
        check_batch_memory([1000, 1001], {"particles": 0}, 2000 * BYTES_PER_PARTICLE, "the budget")
    assert e.value.field == "radius" and "2001 in all" in e.value.reason


def test_packing_errors_never_quote_the_content():
    from gelsweep.engine.genesis import parse_packing

    secret = "s3cr3t-line-of-a-file"
    for text in (f"x,y,r\n{secret},1,1\n", f"{secret}\n1,2,3\n", "x,y,r\n1,2\n"):
        with pytest.raises(ParamError) as e:
            parse_packing(text)
        assert secret not in str(e.value)
    x, r = parse_packing("x,y,r\n1e-3,2e-3,1e-4\n")
    assert x.tolist() == [[1e-3, 2e-3]] and r.tolist() == [1e-4]


@pytest.mark.parametrize(
    "sets,field",
    [
        (["particles=1.5"], "particles"),
        (["particles=2400"], "particles"),
        (["radius=1e-6"], "radius"),  # 4·10⁷ particles: far over any machine's memory at BYTES_PER_PARTICLE
    ],
)
def test_gelsweep_run_exits_2_naming_the_parameter_and_writes_nothing(tmp_path, sets, field):
    out = tmp_path / "out"
    args = [sys.executable, "-m", "gelsweep.engine.cli", "run", "compression", "--out", str(out), "--quiet"]
    for s in sets:
        args += ["--set", s]
    r = subprocess.run(
        args, capture_output=True, text=True, timeout=120, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}
    )
    assert r.returncode == 2, r.stderr
    assert f"parameter {field}:" in r.stderr
    assert not out.exists()


def test_a_packing_given_as_content_runs_like_the_same_file(tmp_path):
    # a service passes the packing's text with the case (Case.inputs) and a label as the
    # parameter; the engine must start from exactly the packing it would read from the file
    import numpy as np

    from gelsweep.engine.genesis import jittered_positions
    from gelsweep.engine.scenarios import Case

    sc = scenarios.get("compression")
    tiny = dict(width=4e-3, height=3e-3, platen_speed=2e-3, max_strain=0.03, strain_increment=2e-3)
    rng = np.random.default_rng(3)
    radii = rng.uniform(0.18e-3, 0.22e-3, 40)
    x, _ = jittered_positions(rng, radii / 0.45, (0.0, 0.0), (4e-3, 2.5e-3))
    text = "x,y,r\n" + "\n".join(f"{a},{b},{c}" for (a, b), c in zip(x, radii))
    f = tmp_path / "pack.csv"
    f.write_text(text)
    from_file = Case("file", sc.validate({**tiny, "packing": str(f)}), 1)
    given = Case("given", sc.validate({**tiny, "packing": "pack.csv@sha256:0123"}), 1, inputs={"packing": text})
    a, b = sc.run([from_file, given], device="cpu")
    assert a.status == b.status == "done", (a.error, b.error)
    assert a.series["stress_strain"] == b.series["stress_strain"]
