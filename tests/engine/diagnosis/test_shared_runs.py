"""Tests that differ only in their nominal rate share one simulation under the quasi-static speed-up.

Reference: the platen speed a test runs at is max(v_nominal, v_I) with v_I the speed whose
inertial number I = (v/H) d sqrt(ρ/p) is the target (compression.quasi_static_speed), and
only a relaxation time (scaled by v_nominal/v) reads the nominal speed afterwards. So two
jobs whose nominal speeds are both below v_I are the same simulation, bit for bit (the
engine is batch-invariant bit for bit): the shared answer must equal each job run alone,
exactly, and must not be shared where a relaxation time or a faster nominal speed makes
them differ.
"""

from __future__ import annotations

import hashlib
import tempfile
from pathlib import Path

import numpy as np
import pytest

from gelsweep.engine.diagnosis.analysis import EngineSimulator
from gelsweep.engine.scenarios import Case, get
from gelsweep.engine.scenarios.compression import make_packings

# a small specimen (~30 discs) to a small strain: the sharing is exact at any size
FIXED = {
    "width": 4e-3,
    "height": 2e-3,
    "friction": 0.5,
    "wall_friction": 0.1,
    "max_inertial_number": 1e-3,
    "modulus": 5e3,
    "max_strain": 0.01,
    "strain_increment": 0.0025,
}
H = FIXED["height"]


@pytest.fixture(scope="module")
def packing():
    with tempfile.TemporaryDirectory() as d:
        yield make_packings([Case("p", get("compression").validate(FIXED), 3)], "cpu", d)[0], Path(d)


def _md5(path) -> str:
    return hashlib.md5(Path(path).read_bytes()).hexdigest()


def test_genesis_does_not_read_the_loading_parameters():
    """Packings of tests that differ only in rate and strain range are the same bytes (so they are made once)."""
    sc = get("compression")
    a = dict(FIXED, platen_speed=1e-3 * H)
    b = dict(FIXED, platen_speed=1e-2 * H, max_strain=0.05, strain_increment=0.001)
    with tempfile.TemporaryDirectory() as d:
        paths = make_packings([Case("a", sc.validate(a), 5), Case("b", sc.validate(b), 5)], "cpu", d)
        assert _md5(paths[0]) == _md5(paths[1])
        sim = EngineSimulator()
        shared = sim.make_packings([a, b, dict(a, friction=0.3)], [5], d)
        assert shared[0] == shared[1] and shared[2] != shared[0]


def test_rate_only_jobs_run_once_and_equal_each_run_alone(packing):
    path, _ = packing
    jobs = [(dict(FIXED, packing=path, platen_speed=r * H), 3) for r in (1e-2, 1e-3, 3e-3)]
    sim = EngineSimulator()
    shared = sim(jobs)
    assert sim.simulations == 1
    for job, got in zip(jobs, shared):
        alone = EngineSimulator()([job])[0]
        assert got is not None and alone is not None
        np.testing.assert_array_equal(got[1], alone[1])
        np.testing.assert_array_equal(got[0], alone[0])


def test_a_relaxation_time_or_a_fast_nominal_speed_is_not_shared(packing):
    path, _ = packing
    visco = [(dict(FIXED, packing=path, platen_speed=r * H, relaxation_time=2.0), 3) for r in (1e-3, 1e-2)]
    sim = EngineSimulator()
    a, b = sim(visco)
    assert sim.simulations == 2
    assert not np.array_equal(a[1], b[1])  # τ scaled by each test's own speed-up

    # the second test's nominal speed is faster than the quasi-static one: it runs at its own
    fast = [(dict(FIXED, packing=path, platen_speed=v), 3) for v in (1e-3 * H, 50.0 * H)]
    sim = EngineSimulator()
    slow_run, fast_run = sim(fast)
    assert sim.simulations == 2
    alone = EngineSimulator()([fast[1]])[0]
    np.testing.assert_array_equal(fast_run[1], alone[1])


def test_a_second_call_for_packings_does_not_overwrite_the_first():
    """The filter makes its calibration and its verification packings in two calls into one folder."""
    sim = EngineSimulator()
    p = dict(FIXED, platen_speed=1e-3 * H)
    with tempfile.TemporaryDirectory() as d:
        first = sim.make_packings([p], [1], d)[0][0]
        before = _md5(first)
        second = sim.make_packings([p], [2], d)[0][0]
        assert second != first and _md5(first) == before and _md5(second) != before
