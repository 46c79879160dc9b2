"""Compression of a single column of discs, read through ``packing``: springs in series.

Reference: a column of N discs between the bottom and top platens is a chain of N + 1
linear normal springs in series: N - 1 disc-disc contacts and two disc-wall contacts, each
k_i from the stiffness law (engine/contact.py ``normal_stiffness``; a wall contact is that of
a disc against its mirror, k_n(R, R)). Quasi-statically every spring carries the platen's
force F, so the platen's travel Δ = F Σ 1/k_i and the column's stiffness is K = 1/Σ(1/k_i).
The scenario reports σ = F/(L t) against ε = Δ/H0 (H0: the seated height, ``height_m``), so
its modulus is E = dσ/dε = K H0/(L t).

What the column needs from a packing file, and nothing more: every disc at the same x, so each
contact normal is exactly vertical in floating point (dx = 0) and no lateral force arises;
a box 8 radii wide, so the side walls (confined mode) are never touched; the discs touching
at zero overlap. Gravity stays on (9.81 m/s²) and the column re-settles under it: the linear
springs make its preload a constant offset of each contact force, which the slope does not see.

Tolerance. Constant offsets do not change the slope: gravity's, and the dashpots' once every
disc moves at its steady speed (each contact then closes at a constant rate). What does is the
seating transient: the platen meets the column at speed v, exciting its lowest mode, whose
force amplitude v·sqrt(K m) (m the column's mass) is, for the equal column below
(m = 1.1e-3 kg, K = 433 N/m, v = 1e-3 m/s), 0.7e-3 N, 1 % of the force gained over the 0-5 %
fit (K·0.05·H0 = 0.069 N). At a restitution of 0.1 the contacts' damping ratio is 0.59, and
the mode's of that order: it decays as exp(-t/τ), τ = sqrt(m/K)/0.59 = 2.8e-3 s, 2 % of the
0.16 s the fit spans, so the slope moves by ~1 % × 2 % = 2e-4: tolerance 2e-3 (measured:
1e-5 to 7e-5). The 0-1 % fit spans a fifth of that time (the transient 9 % of it) and a fifth
of the force (the amplitude 5 % of it): ~5e-3, tolerance 1e-2 (measured: up to 1.5e-3).
float32 platen positions (ulps of 4e-10 m against 1.6e-4 m of travel) add 3e-6.
A chain without the wall springs, (N - 1) springs, would be off by (N + 1)/(N - 1) - 1 ≥ 25 %.
"""

from __future__ import annotations

import numpy as np
import pytest

from gelsweep.engine import scenarios
from gelsweep.engine.scenarios import Case

SC = scenarios.get("compression")
R = 0.2e-3  # m


def _normal_stiffness(law: str, modulus: float, ra: float, rb: float, thickness: float) -> float:
    """k_n [N/m] of the stiffness laws, as docs/physics.md states them (engine/contact.py)."""
    return {
        "deformability": modulus * 2.0 * min(ra, rb) * thickness / (ra + rb),
        "seed": 2.0 * modulus * (ra + rb),
        "harmonic": 2.0 * modulus * ra * rb / (ra + rb),
    }[law]


@pytest.mark.parametrize(
    ("n", "small", "law", "modulus"),
    [
        (8, 1.0, "deformability", 3.9e3),  # equal discs: N + 1 equal springs
        (9, 0.5, "deformability", 3.9e3),  # radii R, R/2, R, ...: disc-disc springs softer than the walls'
        (9, 0.5, "seed", 1e7),  # the seed law (eq 2.8), stiff enough to carry its weight (SPEC erratum 11)
    ],
    ids=["equal", "two-sizes", "seed-law"],
)
def test_a_column_of_discs_is_springs_in_series(tmp_path, n, small, law, modulus):
    radii = np.array([R if i % 2 == 0 else small * R for i in range(n)])
    y = np.cumsum(2.0 * radii) - radii  # each disc on the one below, the first on the bottom platen (y = 0)
    width = 8 * R
    path = tmp_path / "column.csv"
    path.write_text("x,y,r\n" + "".join(f"{width / 2!r},{float(b)!r},{float(r)!r}\n" for b, r in zip(y, radii)))
    p = SC.validate(
        dict(
            packing=str(path),
            width=width,
            height=1.25 * 2.0 * radii.sum(),  # the top platen starts clear of the column
            stiffness_law=law,
            modulus=modulus,
            platen_speed=1e-3,  # 10× the default: quasi-static still (see the tolerance above)
            max_strain=0.05,
        )
    )
    (r,) = SC.run([Case("column", p, 0)], device="cpu")
    assert r.status == "done", r.error
    m = r.metrics
    assert m["resettle_capped"] is False  # the column re-settled to the tolerance, still a column
    t = p["thickness"]
    pairs = [(a, b) for a, b in zip(radii[:-1], radii[1:])] + [(radii[0], radii[0]), (radii[-1], radii[-1])]
    compliance = sum(1.0 / _normal_stiffness(law, modulus, a, b, t) for a, b in pairs)  # Σ 1/k_i [m/N]
    expected = m["height_m"] / (compliance * width * t)  # E = K H0/(L t) [Pa]
    assert m["modulus_Pa"] == pytest.approx(expected, rel=2e-3)
    assert m["modulus_1pct_Pa"] == pytest.approx(expected, rel=1e-2)
