"""Common packings of the periodic cell: made once at one law, loaded at another (scenario ``periodic``, ``packing``).

Why: a cell that makes its own packing runs genesis at the case's own modulus, so two
calibration samples a percent apart start from different packings, and their curves differ
by packing noise (measured in a diagnosis: errors of 2.3 and 3.2 % against one data set
for moduli 5850 and 5950 Pa). From one saved cell, a parameter moves the curve smoothly.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest

from gelsweep.engine import scenarios
from gelsweep.engine.scenarios import Case
from gelsweep.engine.scenarios.periodic import make_cell_packings

SC = scenarios.get("periodic")
BASE = dict(
    particles=96,
    friction=0.5,
    loading="oedometric",
    confining_stress=50.0,
    max_inertial_number=1e-3,
    modulus=5e3,
    max_strain=0.03,
    strain_increment=0.003,
)


@pytest.fixture(scope="module")
def cell():
    with tempfile.TemporaryDirectory() as d:
        paths = make_cell_packings([Case("a", SC.validate(BASE), 4)], "cpu", d)
        yield paths[0], Path(paths[0]).read_text()


def _stress(results):
    assert all(r.status == "done" for r in results), [r.error for r in results]
    return [np.asarray(r.series["stress_strain"]["stress_Pa"]) for r in results]


def test_a_cell_is_the_same_alone_and_in_a_batch(cell):
    """Each world stops the step its genesis ends: its cell does not depend on its batch-mates."""
    _, text = cell
    with tempfile.TemporaryDirectory() as d:
        paths = make_cell_packings(
            [Case("b", SC.validate(dict(BASE, particles=64)), 9), Case("a", SC.validate(BASE), 4)], "cpu", d
        )
        assert Path(paths[1]).read_text() == text


def test_a_saved_cell_continues_as_the_generated_one(cell):
    """Loaded from the file, the test follows the cell that made it.

    Reference: the generated world goes from the end of genesis into the re-balance with the
    same positions (the file keeps 17 digits) and a residual motion below the settle
    tolerance (unbalanced force 1 % of the mean contact force); the saved one starts at rest.
    Tolerance: 2 % of the largest stress, twice that tolerance.
    """
    path, _ = cell
    gen, saved = _stress(SC.run([Case("g", SC.validate(BASE), 4), Case("s", SC.validate(dict(BASE, packing=path)), 4)]))
    assert len(gen) == len(saved)
    assert np.max(np.abs(gen - saved)) <= 0.02 * gen.max()


def test_a_parameter_moves_the_curve_smoothly_from_one_cell(cell):
    """Three moduli 2 % apart: the stress at the last strain is smooth in E_c.

    Reference: from one packing, σ(E_c) is a smooth function, so its second difference is
    small against its first: |σ₃ − 2σ₂ + σ₁| ≤ 0.25 |σ₃ − σ₁| (measured 0.005-0.006 on
    seeds 4-6). A cell generated per modulus breaks it: 9.4, 0.05 and 5.0 on those seeds,
    packing noise as large as the step itself.
    """
    path, _ = cell
    cases = [Case(f"E{E}", SC.validate(dict(BASE, packing=path, modulus=E)), 4) for E in (5000.0, 5100.0, 5200.0)]
    s1, s2, s3 = (a[-1] for a in _stress(SC.run(cases)))
    assert s1 < s2 < s3
    assert abs(s3 - 2 * s2 + s1) <= 0.25 * abs(s3 - s1), (s1, s2, s3)


def test_a_bad_cell_file_names_the_field(tmp_path):
    f = tmp_path / "c.csv"
    f.write_text("x,y,r\n0,0,1e-4\n")
    bad, missing = SC.run(
        [
            Case("x", SC.validate(dict(BASE, packing=str(f))), 1),
            Case("y", SC.validate(dict(BASE, packing=str(tmp_path / "none.csv"))), 1),
        ]
    )
    assert bad.status == "failed" and bad.error.startswith("packing:") and "cell_lx" in bad.error
    assert missing.status == "failed" and missing.error.startswith("packing: no such file")
