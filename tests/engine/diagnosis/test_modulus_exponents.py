"""The staged search's modulus exponent β: measured from two moduli, and the scale fitted with it.

Reference: a curve whose rise above its offset follows (σ − off) ∝ E^β. For curves made
exactly so (no noise), modulus_exponents must return β per point (to rounding: 1e-9), the
scaled curve at c must equal the curve made at c·E, and best_scale must return c to the
grid's accuracy (ln c within 1e-4: the finer grid's step is 0.0035 over a range of ln 1e6,
and a parabola through three points of a smooth minimum is far closer than a step). At β = 1 everywhere the
closed form of before is kept exactly.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gelsweep.engine.diagnosis.analysis import _Test
from gelsweep.engine.diagnosis.measured import MeasuredTest
from gelsweep.engine.diagnosis.staged import best_scale, mean_exponent, modulus_exponents, scaled

OFF = 40.0  # Pa: the confining stress the curves start from
STRAIN = np.linspace(0.005, 0.1, 20)
RISE = 100.0 * (1 - np.exp(-STRAIN / 0.02))  # Pa at the reference modulus
BETA = np.linspace(0.6, 0.0, 20)  # the initial rise follows the modulus, the strength does not


def _test(stress: np.ndarray) -> _Test:
    t = MeasuredTest("t", STRAIN, stress, None, {})
    train = np.ones(len(STRAIN), bool)
    return _Test(t, {}, train, np.zeros(len(STRAIN), bool), False, 1e-2, offset=OFF)


def _curve(c: float, beta: np.ndarray, packing: float = 1.0) -> np.ndarray:
    return OFF + packing * RISE * c**beta


def test_the_per_point_exponent_is_recovered_and_scaling_with_it_is_exact():
    x = _test(_curve(1.0, BETA))
    k = math.exp(0.3)
    packings = (0.9, 1.0, 1.05, 1.1)  # packings differ in level, not in how they follow E
    lo = [np.array([_curve(1.0, BETA, p) for p in packings])]
    hi = [np.array([_curve(k, BETA, p) for p in packings])]
    (e,) = modulus_exponents(lo, hi, k, [x])
    assert abs(e["measured"] - 1.0) > e["half_width_90"]  # not the law's homogeneity
    # the three-point running mean of a linear β is β itself but at the two ends (one-sided)
    assert np.allclose(e["beta"][1:-1], BETA[1:-1], atol=1e-9)
    x.beta = e["beta"]
    assert np.allclose(scaled(_curve(1.0, BETA), 1.7, x)[1:-1], _curve(1.7, BETA)[1:-1], rtol=1e-9)


def test_a_homogeneous_curve_keeps_beta_one_and_the_closed_form():
    x = _test(_curve(2.0, np.ones(20)))
    k = math.exp(0.3)
    lo = [np.array([_curve(1.0, np.ones(20), p) for p in (0.9, 1.0, 1.1)])]
    hi = [np.array([_curve(k, np.ones(20), p) for p in (0.9, 1.0, 1.1)])]
    (e,) = modulus_exponents(lo, hi, k, [x])
    assert e["beta"] == 1.0
    c, err = best_scale([_curve(1.0, np.ones(20))], [x])
    assert c == pytest.approx(2.0, rel=1e-12) and err == pytest.approx(0.0, abs=1e-12)


def test_the_scale_is_fitted_where_the_modulus_acts():
    x = _test(_curve(3.0, BETA))
    x.beta = BETA
    c, err = best_scale([_curve(1.0, BETA)], [x], 1e-3, 1e3)
    assert abs(math.log(c / 3.0)) < 1e-4 and err < 1e-4
    # a strength the model lacks (the later points 20 % higher) does not drag the modulus
    # far: those points carry little weight (β → 0 there)
    stronger = _curve(3.0, BETA) + 0.2 * RISE * (BETA < 0.2)
    x2 = _test(stronger)
    x2.beta = BETA
    c2, _ = best_scale([_curve(1.0, BETA)], [x2], 1e-3, 1e3)
    assert abs(math.log(c2 / 3.0)) < 0.5
    assert 0.0 < mean_exponent([x2]) < 0.6
