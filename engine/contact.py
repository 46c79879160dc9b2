"""Contact force laws as ``@wp.func``: each takes scalars and is testable alone.

Conventions (2D): for a pair (a, b), ``n`` points from a to b, ``t = perp(n)``;
overlap ``delta = R_a + R_b - |x_b - x_a|`` (> 0 in contact). The shear force ``fs``
is the friction on ``a`` along ``t``; it is stored per contact between steps (the
tangential history). In 2D a scalar along ``t`` is the shear vector rotated with the
contact, so no explicit rotation of the history is needed.
"""

import warp as wp

LAW_DEFORMABILITY = wp.constant(0)
LAW_SEED = wp.constant(1)
DASHPOT_FULL = wp.constant(0)
DASHPOT_NO_TENSION = wp.constant(1)
MASS_DISC = wp.constant(0)
MASS_SPHERE = wp.constant(1)

LAW_CODES = {"deformability": 0, "seed": 1}
DASHPOT_CODES = {"full": 0, "no_tension": 1}
MASS_CODES = {"disc": 0, "sphere": 1}


@wp.func
def perp(n: wp.vec2):
    return wp.vec2(-n[1], n[0])


@wp.func
def particle_mass(r: float, density: float, thickness: float, model: int):
    """Disc: ρπr²t; sphere: 4/3·ρπr³ [kg]."""
    if model == MASS_SPHERE:
        return density * 4.0 / 3.0 * wp.pi * r * r * r
    return density * wp.pi * r * r * thickness


@wp.func
def particle_inertia(m: float, r: float, model: int):
    """Disc: m r²/2; sphere: 2/5 m r² [kg m²]."""
    if model == MASS_SPHERE:
        return 0.4 * m * r * r
    return 0.5 * m * r * r


@wp.func
def normal_stiffness(law: int, modulus: float, ra: float, rb: float, thickness: float):
    """k_n [N/m]: seed eq 2.8 (3D form) or the size-free 2D deformability law."""
    if law == LAW_SEED:
        return 2.0 * modulus * (ra + rb)
    return modulus * 2.0 * wp.min(ra, rb) * thickness / (ra + rb)


@wp.func
def dashpot_coefficient(beta: float, m_c: float, k: float):
    """η = 2β·sqrt(m_c k) [N s/m] (seed eq 2.11)."""
    return 2.0 * beta * wp.sqrt(m_c * k)


@wp.func
def linear_contact(
    delta: float,
    delta_rate: float,
    vs: float,
    shear_old: float,
    kn: float,
    ks: float,
    eta_n: float,
    eta_s: float,
    mu: float,
    dt: float,
    dashpot: int,
):
    """Linear spring-dashpot with incremental shear spring and Coulomb cap.

    Returns (F_n, F_s, stored shear spring force). F_n > 0 repels.
    ``vs`` is the tangential velocity of b relative to a at the contact, along t.
    When sliding, the stored spring force is reset to the Coulomb limit.
    """
    fn = kn * delta + eta_n * delta_rate
    if dashpot == DASHPOT_NO_TENSION:
        fn = wp.max(fn, 0.0)
    spring = shear_old + ks * vs * dt
    fs = spring + eta_s * vs
    cap = mu * wp.max(fn, 0.0)
    if wp.abs(fs) > cap:
        if fs > 0.0:
            fs = cap
        else:
            fs = -cap
        spring = fs
    return wp.vec3(fn, fs, spring)
