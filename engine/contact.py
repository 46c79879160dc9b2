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
LAW_HARMONIC = wp.constant(2)
DASHPOT_FULL = wp.constant(0)
DASHPOT_NO_TENSION = wp.constant(1)
MASS_DISC = wp.constant(0)
MASS_SPHERE = wp.constant(1)

LAW_CODES = {"deformability": 0, "seed": 1, "harmonic": 2}
DASHPOT_CODES = {"full": 0, "no_tension": 1}
MASS_CODES = {"disc": 0, "sphere": 1}
VDW_SEED = wp.constant(0)
VDW_CUTOFF = wp.constant(1)
VDW_LAW_CODES = {"seed": 0, "cutoff": 1}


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
    """k_n [N/m]: seed eq 2.8 (3D form), harmonic (YADE's FrictMat) or the size-free 2D deformability law."""
    if law == LAW_SEED:
        return 2.0 * modulus * (ra + rb)
    if law == LAW_HARMONIC:
        # YADE's Ip2_FrictMat_FrictMat_FrictPhys for one material: the two spheres' E·2R
        # springs in series, 2E R_a R_b/(R_a+R_b); E R against a wall (a mirror of radius R)
        return 2.0 * modulus * ra * rb / (ra + rb)
    return modulus * 2.0 * wp.min(ra, rb) * thickness / (ra + rb)


@wp.func
def dashpot_coefficient(beta: float, m_c: float, k: float):
    """η = 2β·sqrt(m_c k) [N s/m] (seed eq 2.11)."""
    return 2.0 * beta * wp.sqrt(m_c * k)


@wp.func
def linear_contact(
    fn_elastic: float,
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
    ``fn_elastic`` is the spring's normal force, k_n δ for the linear law (or an extension's).
    ``vs`` is the tangential velocity of b relative to a at the contact, along t.
    When sliding, the stored spring force is reset to the Coulomb limit.
    """
    fn = fn_elastic + eta_n * delta_rate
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


@wp.func
def capillary_force(gap: float, ra: float, rb: float, v_bridge: float, gamma: float, theta: float):
    """Soulié et al. (2006) capillary bridge force [N], attractive magnitude.

    F = π γ sqrt(R_a R_b) [c + exp(a D/R_a + b)] with R_a the larger radius, V* = V_b/R_a³:
    a = -1.1 V*^-0.53, b = (-0.148 ln V* - 0.96) θ² - 0.0082 ln V* + 0.48,
    c = 0.0018 ln V* + 0.078. In overlap (gap < 0) the force keeps its D = 0 value.
    """
    r1 = wp.max(ra, rb)
    r2 = wp.min(ra, rb)
    vs = v_bridge / (r1 * r1 * r1)
    lv = wp.log(vs)
    a = -1.1 * wp.pow(vs, -0.53)
    b = (-0.148 * lv - 0.96) * theta * theta - 0.0082 * lv + 0.48
    c = 0.0018 * lv + 0.078
    d = wp.max(gap, 0.0)
    return wp.pi * gamma * wp.sqrt(r1 * r2) * (c + wp.exp(a * d / r1 + b))


@wp.func
def rupture_distance(v_bridge: float, theta: float):
    """Lian et al. (1993): D_rupture = (1 + θ/2) V_b^(1/3) [m]."""
    return (1.0 + 0.5 * theta) * wp.pow(v_bridge, 1.0 / 3.0)


@wp.func
def particle_liquid(r: float, water_content: float):
    """V_L = ω_c (4/3) π R³ [m³]: the seed uses the sphere volume even in 2D."""
    return water_content * 4.0 / 3.0 * wp.pi * r * r * r


@wp.func
def bridge_volume(ra: float, rb: float, na: int, nb: int, water_content: float):
    """V_b = V_L,a/n_a + V_L,b/n_b (seed eq 2.20) [m³]; a particle's liquid is shared among its bridges."""
    return particle_liquid(ra, water_content) / float(wp.max(na, 1)) + particle_liquid(rb, water_content) / float(
        wp.max(nb, 1)
    )


@wp.func
def vdw_force(gap: float, ra: float, rb: float, hamaker: float, z0: float, law: int):
    """Van der Waals attraction [N] (seed eq 2.28, SPEC §4), R_eq = R_a R_b/(R_a + R_b).

    z0 <= z <= R_eq/4: A R_eq/(6 z²); zero beyond R_eq/4. Below z0, by ``law``:
    ``VDW_SEED`` (the thesis's): linear from 0 at z = 0 to A R_eq/(6 z0²) at z0, zero in
    overlap (the spring takes over); ``VDW_CUTOFF`` (the literature's): held at
    A R_eq/(6 z0²) for every z < z0, in overlap too.
    """
    req = ra * rb / (ra + rb)
    if gap > 0.25 * req:
        return 0.0
    if gap < z0:
        if law == VDW_CUTOFF:
            return hamaker * req / (6.0 * z0 * z0)
        if gap <= 0.0:
            return 0.0
        return hamaker * req * gap / (6.0 * z0 * z0 * z0)
    return hamaker * req / (6.0 * gap * gap)


# --- model extensions (candidate causes of a misfit; each off by default) ---------------

POWER_LAW_REFERENCE = wp.constant(0.05)  # overlap / smaller radius at which the power law equals the linear spring


@wp.func
def power_law_spring(kn: float, delta: float, exponent: float, r_min: float):
    """Elastic normal force [N]: k_n δ (δ/δ_ref)^(m-1), δ_ref = 5 % of the smaller radius.

    m = 1 is the linear spring; m = 1.5 has Hertz's exponent (stiffening with overlap).
    """
    if exponent == 1.0 or delta <= 0.0:
        return kn * delta
    return kn * delta * wp.pow(delta / (POWER_LAW_REFERENCE * r_min), exponent - 1.0)


@wp.func
def maxwell_arm(f_old: float, k_arm: float, delta_rate: float, dt: float, tau: float):
    """Force [N] of a spring k_arm in series with a dashpot of relaxation time τ = η/k_arm.

    The arm sits in parallel with the elastic spring (a standard linear solid): it stiffens
    fast loading and relaxes with e^(-t/τ) at rest. Updated exactly for a constant rate over
    the step, so it is stable for any τ/dt.
    """
    if tau <= 0.0:
        return 0.0
    decay = wp.exp(-dt / tau)
    return f_old * decay + k_arm * delta_rate * tau * (1.0 - decay)


@wp.func
def rolling_moment(m_old: float, k_roll: float, dtheta: float, cap: float):
    """Elastic-plastic rolling resistance (Ai et al. 2011, type C) [N m] on particle a.

    M ← M - k_r Δθ_r with Δθ_r = (ω_a - ω_b) dt, capped at μ_r R_r F_n.
    """
    m = m_old - k_roll * dtheta
    if m > cap:
        m = cap
    elif m < -cap:
        m = -cap
    return m
