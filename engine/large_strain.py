"""Large-deformation normal contact for soft grains (``contact_law=tatara``).

Tatara's extended Hertz relation for an elastic sphere compressed between two rigid
plates (Tatara 1989, J. Eng. Mater. Technol. 111:163; 1991, 113:285; used for elastomer
and hydrogel micro-spheres by Liu, Williams & Briscoe 1998, J. Phys. D 31:294). Per pole
the approach is Hertz's minus the Boussinesq displacement the same load causes at the
opposite pole, a depth 2R away, which the half-space picture counts twice:

    w(F) = a²/R - F (1+ν)/(2πE) [2(1-ν)/sqrt(a² + 4R²) + 4R²/(a² + 4R²)^(3/2)],
    a³ = 3 (1-ν²) F R/(4E)  (Hertz's contact radius).

The correction grows with a, so the grain stiffens beyond Hertz as it is squeezed.

A DEM contact (overlap δ, same material on both sides) splits δ into one pole approach of
each grain: for a pair, δ = a²/R_eff - F Σ_i B(a, R_i), with a³ = 3 F R_eff/(4E*),
E* = E/(2(1-ν²)), 1/R_eff = 1/R_a + 1/R_b; for a rigid wall, R_eff = R, E* = E/(1-ν²) and
one correction term. For two equal grains it is twice the sphere-on-plate pole approach,
exactly Tatara's symmetric case. The relation is solved for a by Newton's method
(parametrised by a it is explicit); the tangent stiffness dF/dδ feeds the dashpot and the
shear spring, as k_n does for the linear law.

The engine's grains are discs of thickness t: a disc stands for t/(2R̄) spheres in a row
across the thickness (R̄ the pair's mean radius, the grain's own on a wall), so the force
is Tatara's sphere force × t/(R_a + R_b) (t/(2R) on a wall). At t = 2R, a monolayer as
``mass_model=sphere`` compares with 3D codes, it is the sphere force itself. The
force then scales as E_c t R f(δ/R) and its tangent as E_c t: size-free in 2D, like the
``deformability`` stiffness law.
"""

from __future__ import annotations

import math

import numpy as np

CONTACT_LAW_CODES = {"linear": 0, "tatara": 1}
CONTACT_LAWS = tuple(CONTACT_LAW_CODES)

# Largest pair overlap over the smaller radius a tatara world may reach before it fails:
# 1.4 R is 70 % compression of each of two equal grains (a wall contact compresses one grain
# by its whole overlap: there the limit is half of it, 0.7 R). Tatara's relation is validated
# to about 50 % compression (1.0 R); past it the relation stays smooth and monotonic (the
# approach grows with the load to δ ≈ 9.7 R), so the limit guards against a runaway (an
# unstable step, a grain squeezed through its neighbours), not the range: a confined specimen
# of the default size (20 mm × 10 mm, ~1020 discs) reaches 1.2 R near strain 0.6 in the tail
# of its contact forces (docs/large-strain.md): a limit of 1.2 R would stop it there.
TATARA_OVERLAP_LIMIT = 1.4
# The overlap at which the time step takes the law's tangent (60 % compression): a contact
# past it, up to the limit, is at most 1.13 times as stiff (a wall at 0.7 R: 2.54 against
# 2.24 E t), well inside the safety factor, and the step of every run is that of before.
TATARA_STEP_OVERLAP = 1.2
LINEAR_OVERLAP_LIMIT = 0.5


def _correction(a, r, nu, c):
    q = a * a + 4.0 * r * r
    s = np.sqrt(q)
    return c * (2.0 * (1.0 - nu) / s + 4.0 * r * r / (q * s)), c * (
        -2.0 * (1.0 - nu) * a / (q * s) - 12.0 * r * r * a / (q * q * s)
    )


def tatara_of_radius(a, ra: float, rb: float | None, modulus: float, nu: float, thickness: float):
    """Closed form parametrised by the contact radius a [m]: (δ [m], F [N], dF/dδ [N/m]).

    ``rb`` None: a rigid wall. Vectorised over ``a``.
    """
    a = np.asarray(a, dtype=float)
    es = modulus / (1.0 - nu * nu)
    if rb is None:
        reff, col, radii = ra, thickness / (2.0 * ra), (ra,)
    else:
        reff, es, col, radii = ra * rb / (ra + rb), 0.5 * es, thickness / (ra + rb), (ra, rb)
    c = (1.0 + nu) / (2.0 * math.pi * modulus)
    f = 4.0 * es * a**3 / (3.0 * reff)
    fp = 4.0 * es * a**2 / reff
    b = sum(_correction(a, r, nu, c)[0] for r in radii)
    db = sum(_correction(a, r, nu, c)[1] for r in radii)
    delta = a * a / reff - f * b
    ddelta = 2.0 * a / reff - fp * b - f * db
    return delta, col * f, col * fp / ddelta


def tatara_force(
    delta: float, ra: float, rb: float | None, modulus: float, nu: float, thickness: float
) -> tuple[float, float]:
    """(F [N], dF/dδ [N/m]) at overlap δ [m], by bisection on a (a reference independent of
    the device's Newton iteration)."""
    if delta <= 0:
        return 0.0, 0.0
    lo, hi = 0.0, 2.0 * max(ra, rb or ra)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if tatara_of_radius(mid, ra, rb, modulus, nu, thickness)[0] < delta:
            lo = mid
        else:
            hi = mid
    _, f, k = tatara_of_radius(0.5 * (lo + hi), ra, rb, modulus, nu, thickness)
    return float(f), float(k)


def tatara_peak_stiffness(
    modulus: float, nu: float, thickness: float, r_min: float, r_max: float, overlap_limit: float = TATARA_STEP_OVERLAP
) -> float:
    """Largest tangent stiffness the time step allows for [N/m]: pairs at
    ``overlap_limit``·R_min (by default ``TATARA_STEP_OVERLAP``) (two smallest grains, and the smallest with the largest) and a
    wall at half that overlap (the same compression of its one grain), the stiffest.

    It enters the pair mode ω² = 2k/m_min as the linear law's k_n does, where that mode is
    also a disc's between two walls: a tatara wall contact is about twice as stiff as a
    pair at the same grain compression, so here too the bound covers a disc squeezed
    between two walls at the limit.
    """
    pairs = [tatara_force(overlap_limit * r_min, r_min, rb, modulus, nu, thickness)[1] for rb in (r_min, r_max)]
    wall = tatara_force(0.5 * overlap_limit * r_min, r_min, None, modulus, nu, thickness)[1]
    return max(max(pairs), wall)


def tatara_overlap(force, ra: float, rb: float | None, modulus: float, nu: float, thickness: float):
    """Overlap δ [m] at which the contact carries ``force`` [N] (explicit: F gives a). Vectorised."""
    force = np.asarray(force, dtype=float)
    es = modulus / (1.0 - nu * nu)
    if rb is None:
        reff, col = ra, thickness / (2.0 * ra)
    else:
        reff, es, col = ra * rb / (ra + rb), 0.5 * es, thickness / (ra + rb)
    a = np.cbrt(3.0 * reff * force / (4.0 * es * col))
    return tatara_of_radius(a, ra, rb, modulus, nu, thickness)[0]
