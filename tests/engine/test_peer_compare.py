"""bench/peers.py's curve comparison on synthetic curves (no peer code needed)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
import peers  # noqa: E402


def curve(h_seat: float, h_ref: float, modulus: float) -> dict:
    """σ = modulus·(h_ref - h)/h_ref against the platen height h, recorded from the seating at h_seat
    (3997 samples, ~2.5e-5 apart, none on the edge of a ±0.005 window)."""
    h = h_seat * (1 - np.linspace(0, 0.1, 3997))
    return {
        "height_m": h_seat,
        "strain": ((h_seat - h) / h_seat).tolist(),
        "stress_Pa": (modulus * (h_ref - h) / h_ref).tolist(),
    }


def test_common_origin_removes_a_seating_offset():
    # one specimen (σ linear in the platen's travel from h_ref = 10 mm), recorded by two codes
    # whose platens seated 30 µm apart: from its own seating the lower one is 0.003 of strain
    # further at ε = 0.02, σ = E(1 - 0.997·0.98) = 1.147·E·0.02, +14.7 %; from one seated
    # height the curves are the same line (the modulus to rounding; each window's stress to
    # the window's sampling, as the rebased samples sit on another grid). Each window mean
    # is over ~400 samples 2.5e-5 apart; one sample more or less at an edge moves a window's
    # mean strain by up to 1.3e-5, 0.07 % of 0.02, so a ratio of two by up to ~0.15 %: ±0.003
    ref = curve(10.0e-3, 10.0e-3, 2e4)
    other = curve(9.97e-3, 10.0e-3, 2e4)
    c = peers.compare(ref, other)
    assert c["seated_height_rel_diff"] == pytest.approx(-3e-3)
    assert c["stress_at_0.02_rel_diff"] == pytest.approx(0.147, abs=0.003)
    assert not c["agrees"]
    co = c["common_origin"]
    for e in peers.STRAINS:
        assert abs(co[f"stress_at_{e:g}_rel_diff"]) < 0.003
    assert abs(co["modulus_rel_diff"]) < 1e-9 and co["agrees"]


def test_a_stiffer_peer_fails_the_bar():
    # 12 % stiffer everywhere: every relative difference is +12 %, outside the 10 % bar
    ref = curve(10.0e-3, 10.0e-3, 2e4)
    other = curve(10.0e-3, 10.0e-3, 2.24e4)
    c = peers.compare(ref, other)
    assert c["modulus_rel_diff"] == pytest.approx(0.12, rel=1e-6)
    assert c["max_abs_rel_diff"] == pytest.approx(0.12, rel=1e-6)
    assert not c["agrees"] and not c["common_origin"]["agrees"]
