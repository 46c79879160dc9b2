"""Device side of ``contact_law=tatara`` (the relation, its source and conventions: engine/large_strain.py)."""

import warp as wp

CONTACT_LINEAR = wp.constant(0)
CONTACT_TATARA = wp.constant(1)
NEWTON_STEPS = wp.constant(5)  # from Hertz's a the residual falls to ~1e-10 R in 4 (float64); float32 needs no more


@wp.func
def tatara_correction(a: float, r: float, nu: float, c: float):
    """Boussinesq axial displacement per unit force at depth 2R under a load of radius a
    [m/N], and its derivative in a [1/N]; ``c`` = (1+ν)/(2πE)."""
    q = a * a + 4.0 * r * r
    s = wp.sqrt(q)
    b = c * (2.0 * (1.0 - nu) / s + 4.0 * r * r / (q * s))
    db = c * (-2.0 * (1.0 - nu) * a / (q * s) - 12.0 * r * r * a / (q * q * s))
    return wp.vec2(b, db)


@wp.func
def tatara_contact(delta: float, ra: float, rb: float, wall: int, modulus: float, nu: float, thickness: float):
    """Tatara normal contact for overlap δ [m]: (F [N], tangent dF/dδ [N/m], contact radius a [m]).

    ``rb`` is ignored for a wall contact (``wall`` != 0, a rigid plane). F and dF/dδ are
    for a disc of thickness t (the sphere values × t/(R_a + R_b), t/(2R_a) on a wall).
    """
    if delta <= 0.0:
        return wp.vec3(0.0, 0.0, 0.0)
    reff = ra
    es = modulus / (1.0 - nu * nu)
    col = thickness / (2.0 * ra)
    if wall == 0:
        reff = ra * rb / (ra + rb)
        es = 0.5 * es
        col = thickness / (ra + rb)
    c = (1.0 + nu) / (2.0 * wp.pi * modulus)
    a = wp.sqrt(reff * delta)  # Hertz's contact radius: Tatara's a lies above it
    fp = float(0.0)
    dp = float(1.0)
    for _k in range(NEWTON_STEPS):
        f = 4.0 * es * a * a * a / (3.0 * reff)
        fp = 4.0 * es * a * a / reff
        ba = tatara_correction(a, ra, nu, c)
        bsum = ba[0]
        dbsum = ba[1]
        if wall == 0:
            bb = tatara_correction(a, rb, nu, c)
            bsum += bb[0]
            dbsum += bb[1]
        d = a * a / reff - f * bsum
        dp = 2.0 * a / reff - fp * bsum - f * dbsum
        a = wp.max(a - (d - delta) / dp, 0.0)
    f = 4.0 * es * a * a * a / (3.0 * reff)
    fp = 4.0 * es * a * a / reff
    return wp.vec3(col * f, col * fp / dp, a)


@wp.func
def tatara_wall_limit(olim: float):
    """Overlap limit of a wall contact over the radius [-]: a wall compresses one grain by
    the whole overlap, a pair each of its two by half of it."""
    return 0.5 * olim
