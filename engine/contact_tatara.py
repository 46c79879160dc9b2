"""Device side of ``contact_law=tatara`` (the relation, its source and conventions: engine/large_strain.py)."""

import warp as wp

CONTACT_LINEAR = wp.constant(0)
CONTACT_TATARA = wp.constant(1)
# from Hertz's a, float32 precision (relative 5e-7 in F and in dF/dδ, δ up to 1.4 R for a pair
# and 0.7 R on a wall, radius ratios 0.25-1) is reached in 4 steps; a fifth changes nothing
NEWTON_STEPS = wp.constant(4)


@wp.func
def tatara_correction(a: float, r: float, nu: float, c: float):
    """Boussinesq axial displacement per unit force at depth 2R under a load of radius a
    [m/N], and its derivative in a [1/N]; ``c`` = (1+ν)/(2πE).

    B = c (2(1-ν)/s + 4R²/s³) and dB/da = -c a (2(1-ν) + 12R²/s²)/s³ with s = sqrt(a² + 4R²):
    one division (1/s) where the quotients would take four.
    """
    r2 = r * r
    u = 1.0 / wp.sqrt(a * a + 4.0 * r2)
    u2 = u * u
    u3 = u2 * u
    k = 2.0 * (1.0 - nu)
    b = c * (k * u + 4.0 * r2 * u3)
    db = -c * a * u3 * (k + 12.0 * r2 * u2)
    return wp.vec2(b, db)


@wp.func
def tatara_contact(delta: float, ra: float, rb: float, wall: int, modulus: float, nu: float, thickness: float):
    """Tatara normal contact for overlap δ [m]: (F [N], tangent dF/dδ [N/m], contact radius a [m]).

    ``rb`` is ignored for a wall contact (``wall`` != 0, a rigid plane). F and dF/dδ are
    for a disc of thickness t (the sphere values × t/(R_a + R_b), t/(2R_a) on a wall).
    Newton on δ(a) = a²/R* - F(a) (B_a(a) + B_b(a)), F = 4E* a³/(3R*), from Hertz's a.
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
    inv_r = 1.0 / reff
    kf = 4.0 * es * inv_r / 3.0  # F = kf a³
    kp = 4.0 * es * inv_r  # dF/da = kp a²
    a = wp.sqrt(reff * delta)  # Hertz's contact radius: Tatara's a lies above it
    dp = float(1.0)
    for _k in range(NEWTON_STEPS):
        a2 = a * a
        f = kf * a2 * a
        fp = kp * a2
        ba = tatara_correction(a, ra, nu, c)
        bsum = ba[0]
        dbsum = ba[1]
        if wall == 0:
            bb = tatara_correction(a, rb, nu, c)
            bsum += bb[0]
            dbsum += bb[1]
        d = a2 * inv_r - f * bsum
        dp = 2.0 * a * inv_r - fp * bsum - f * dbsum
        a = wp.max(a - (d - delta) / dp, 0.0)
    a2 = a * a
    return wp.vec3(col * kf * a2 * a, col * kp * a2 / dp, a)


@wp.func
def tatara_wall_limit(olim: float):
    """Overlap limit of a wall contact over the radius [-]: a wall compresses one grain by
    the whole overlap, a pair each of its two by half of it."""
    return 0.5 * olim
