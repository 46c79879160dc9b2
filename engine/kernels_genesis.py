"""Specimen genesis on the device, shared by every scenario that makes a packing.

Phase 0 grows the radii from the start scale s0 to full size (then relaxes), without
gravity; phase 1 settles under gravity until the mean unbalanced force is a small
fraction of the mean weight. Both run dry and frictionless, with strong local damping:
only the end state matters (SPEC §5). Scenarios call :func:`genesis_phase` from their
per-world kernels and take over once it reports the settle finished.
"""

import warp as wp

from .contact import particle_mass

wp.set_module_options({"enable_backward": False})  # no gradients are taken: skip compiling the adjoint kernels


@wp.func
def unbalanced_force_ratio(
    start: int,
    count: int,
    particle_active: wp.array(dtype=int),
    particle_radius0: wp.array(dtype=float),
    particle_growth: wp.array(dtype=float),
    particle_f: wp.array(dtype=wp.vec2),
    density: float,
    thickness: float,
    mass_model: int,
    gravity: float,
):
    """Σ|F_i + m_i g| / Σ m_i g over one world's active particles [-]: 0 at static equilibrium."""
    unbal = float(0.0)
    weight = float(0.0)
    for k in range(count):
        i = start + k
        if particle_active[i] != 0:
            m = particle_mass(particle_radius0[i] * particle_growth[i], density, thickness, mass_model)
            unbal += wp.length(particle_f[i] + wp.vec2(0.0, -m * gravity))
            weight += m * gravity
    return unbal / wp.max(weight, 1e-30)


@wp.func
def genesis_phase(
    w: int,
    phase: int,
    ps: int,
    start: int,
    count: int,
    grow: int,
    relax: int,
    check: int,
    min_settle: int,
    max_settle: int,
    s0: float,
    tol: float,
    damping: float,
    gravity: float,
    density: float,
    thickness: float,
    mass_model: int,
    particle_active: wp.array(dtype=int),
    particle_radius0: wp.array(dtype=float),
    particle_growth: wp.array(dtype=float),
    particle_f: wp.array(dtype=wp.vec2),
    world_radius_scale: wp.array(dtype=float),
    world_gravity_now: wp.array(dtype=float),
    world_mu_now: wp.array(dtype=float),
    world_mu_wall_now: wp.array(dtype=float),
    world_alpha_now: wp.array(dtype=float),
    world_capillary: wp.array(dtype=int),
    world_vdw: wp.array(dtype=int),
):
    """One step of phase 0 (grow) or 1 (settle) for world ``w`` at phase step ``ps``.

    Returns (1 if the phase ended this step else 0, the unbalanced-force ratio when it
    was evaluated this step, else -1).
    """
    world_capillary[w] = 0
    world_vdw[w] = 0
    world_mu_now[w] = 0.0
    world_mu_wall_now[w] = 0.0
    world_alpha_now[w] = damping
    done = float(0.0)
    ratio = float(-1.0)
    if phase == 0:
        world_gravity_now[w] = 0.0
        world_radius_scale[w] = s0 + (1.0 - s0) * wp.min(1.0, float(ps) / float(wp.max(grow, 1)))
        if ps >= grow + relax:
            world_radius_scale[w] = 1.0
            done = 1.0
    else:
        world_gravity_now[w] = gravity
        if ps % check == 0:
            ratio = unbalanced_force_ratio(
                start,
                count,
                particle_active,
                particle_radius0,
                particle_growth,
                particle_f,
                density,
                thickness,
                mass_model,
                gravity,
            )
            if (ps >= min_settle and ratio < tol) or ps >= max_settle:
                done = 1.0
    return wp.vec2(done, ratio)


@wp.func
def start_test_law(
    w: int,
    dt: float,
    capillary: int,
    vdw: int,
    world_mu: wp.array(dtype=float),
    world_mu_wall: wp.array(dtype=float),
    world_alpha: wp.array(dtype=float),
    world_dt: wp.array(dtype=float),
    world_mu_now: wp.array(dtype=float),
    world_mu_wall_now: wp.array(dtype=float),
    world_alpha_now: wp.array(dtype=float),
    world_capillary: wp.array(dtype=int),
    world_vdw: wp.array(dtype=int),
):
    """Specimen made: the test's friction, local damping, cohesion and time step ``dt`` [s] come on.

    Genesis ran at a longer step: without friction no shear mode bounds it.
    """
    world_mu_now[w] = world_mu[w]
    world_mu_wall_now[w] = world_mu_wall[w]
    world_alpha_now[w] = world_alpha[w]
    world_capillary[w] = capillary
    world_vdw[w] = vdw
    world_dt[w] = dt
