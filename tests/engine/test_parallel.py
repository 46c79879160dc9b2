"""CPU sub-batches in several processes give the results of one batch, bit for bit."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from gelsweep.engine.cli import main
from gelsweep.engine.scenarios import Case, get
from gelsweep.engine.scenarios.parallel import deal, run_split


def _physics(case: dict) -> dict:
    # batch_size and the wall times are the only metrics a split may change
    return {
        **case,
        "metrics": {k: v for k, v in case["metrics"].items() if not k.startswith("batch_") and "wall_time" not in k},
    }


def test_cases_are_dealt_round_robin():
    assert deal(7, 3) == [[0, 3, 6], [1, 4], [2, 5]]
    assert deal(2, 8) == [[0], [1]]
    assert deal(5, 1) == [[0, 1, 2, 3, 4]]


SMALL = {
    "width": 4e-3,
    "height": 3e-3,
    "platen_speed": 2e-3,
    "max_strain": 0.03,
    "strain_increment": 2e-3,
}  # ~60 discs, fast platen


@pytest.mark.parametrize(
    "scenario,variants",
    [
        (
            "collision",
            [
                {"speed": 0.1, "cor": 0.5},
                {"speed": 0.3, "cor": 0.5},
                {"speed": 0.2, "cor": 0.9},
                {"speed": 0.4, "cor": 0.1},
                {"speed": 0.5, "cor": 0.7},
            ],
        ),
        # dealt into {0, 2} and {1, 3}: the first sub-batch runs the contact kernel without the
        # model extensions, the second and the whole batch the one with them
        (
            "compression",
            [
                dict(SMALL, cor=0.3),
                dict(SMALL, stiffness_exponent=1.5),
                dict(SMALL, friction=0.2),
                dict(SMALL, stiffness_exponent=1.2),
            ],
        ),
    ],
)
def test_sub_batches_equal_one_batch(scenario, variants):
    # batch invariance (DESIGN.md, engine requirement 1) makes a split exact on CPU:
    # identical metrics and curves, whichever process ran a case
    sc = get(scenario)
    cases = [Case(f"c{k}", sc.validate(v), k) for k, v in enumerate(variants)]
    seen = []
    split = run_split(scenario, cases, "cpu", 2, progress=lambda f, m: seen.append(m))
    whole = sc.run(cases, device="cpu")
    assert [r.id for r in split] == [c.id for c in cases]
    for a, b in zip(split, whole):
        assert (a.status, a.series) == (b.status, b.series)
        assert _physics({"metrics": a.metrics}) == _physics({"metrics": b.metrics})
    assert sorted(r.metrics["batch_size"] for r in split) == sorted(len(g) for g in deal(len(cases), 2) for _ in g)
    assert seen and seen[-1] == "2/2 sub-batches finished"


def test_cli_jobs_writes_the_same_summary(tmp_path):
    args = ["run", "collision", "--sweep", "speed=0.1,0.2,0.3", "--sweep", "cor=0.5,0.9", "--quiet"]
    one = CliRunner().invoke(main, [*args, "--out", str(tmp_path / "one")])
    two = CliRunner().invoke(main, [*args, "--jobs", "3", "--out", str(tmp_path / "two")])
    assert one.exit_code == 0 and two.exit_code == 0, (one.output, two.output)
    assert "3 sub-batches side by side" in two.output
    a = json.loads((tmp_path / "one" / "summary.json").read_text())["cases"]
    b = json.loads((tmp_path / "two" / "summary.json").read_text())["cases"]
    assert len(a) == 6 and [_physics(x) for x in a] == [_physics(x) for x in b]


def test_a_failing_sub_batch_names_its_cases():
    cases = [Case(f"c{k}", {}, 0) for k in range(3)]
    with pytest.raises(RuntimeError, match=r"sub-batch [12]/2 \(cases c[0-2](, c2)?\) failed: UnknownScenario"):
        run_split("no-such-scenario", cases, "cpu", 2)
