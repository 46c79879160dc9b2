"""The packing term of the staged diagnosis's 90 % intervals covers the truth 90 % of the time."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gelsweep.engine.diagnosis.staged import combine_interval, packing_quantile


def test_the_packing_quantile_is_students_t():
    # t(0.95) at 3 and 9 degrees of freedom (tables: 2.353, 1.833); the normal's 1.645 in the limit
    assert packing_quantile(4) == pytest.approx(2.3534, abs=1e-4)
    assert packing_quantile(10) == pytest.approx(1.8331, abs=1e-4)
    assert packing_quantile(100_000) == pytest.approx(1.6449, abs=1e-3)


@pytest.mark.parametrize("n,m", [(4, 1), (4, 4), (3, 4)])
def test_the_packing_interval_covers_at_its_level(n, m):
    # Each of n calibration packings fits θ + ε_p, ε ~ N(0, σ); the data's m packings are off by
    # their own mean deviation δ ~ N(0, σ/√m). The estimate is the packings' mean, so
    # (estimate − θ − δ)/(s_p √(1/n + 1/m)) is Student-t at n − 1 degrees of freedom, s_p the
    # fits' sample deviation. The truth the data were made with is θ; a flat profile (zero
    # width) leaves the packing term alone. Over 40 000 draws the coverage's standard error is
    # √(0.9·0.1/40000) = 0.0015: 0.90 ± 0.006 is four of them. The normal quantile 1.645 gives
    # 0.76-0.80 here, far outside.
    rng = np.random.default_rng(7)
    draws, sigma, theta = 40_000, 0.08, 1.0
    fits = theta + sigma * rng.standard_normal((draws, n))
    offset = sigma / math.sqrt(m) * rng.standard_normal(draws)
    best = fits.mean(axis=1) - offset
    sp = fits.std(axis=1, ddof=1)
    hit = 0
    for b, s in zip(best, sp, strict=True):
        lo, hi = combine_interval(float(b), (float(b), float(b)), float(s), n, float(m), log=False)
        hit += lo <= theta <= hi
    assert hit / draws == pytest.approx(0.90, abs=0.006)
