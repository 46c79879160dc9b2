"""Specimen genesis on the device, shared by every scenario that makes a packing.

Phase 0 grows the radii from the start scale s0 to full size (then relaxes), without
gravity; phase 1 settles under gravity until the mean unbalanced force is a small
fraction of the mean weight. Both run dry and frictionless, with strong local damping:
only the end state matters (SPEC §5). Scenarios call :func:`genesis_phase` from their
per-world kernels and take over once it reports the settle finished.
"""

import warp as wp

from ..contact import particle_mass

wp.set_module_options({"enable_backward": False})  # no gradients are taken: skip compiling the adjoint kernels


@wp.struct
class GenesisConfig:
    """Model: a world's genesis (grow, relax, settle) and the test's law that comes on after it."""

    grow_steps: int  # steps growing the radii from s0 to full size, without gravity
    relax_steps: int  # steps at full size after growing, still without gravity
    check_every: int  # steps between unbalanced-force checks while settling
    min_settle_steps: int  # settling lasts at least this many steps
    max_settle_steps: int  # and at most this many
    s0: float  # radius scale at the start of growth [-]
    settle_tolerance: float  # mean unbalanced force / mean weight that ends settling [-]
    damping: float  # local damping while the specimen is made [-]
    dt_test: float  # the test's time step [s] (start_test_law)
    capillary: int  # 1: the test's capillary cohesion is on
    vdw: int  # 1: the test's van der Waals cohesion is on


def genesis_config(
    grow: int,
    relax: int,
    check: int,
    min_settle: int,
    max_settle: int,
    s0: float,
    settle_tolerance: float,
    damping: float,
    dt_test: float,
    cohesion,
) -> dict:
    """A GenesisConfig row for gelsweep.engine.structs.struct_array (host values; ``cohesion``: the test's
    gelsweep.engine.params.Cohesion, whose capillary and van der Waals switches come on with its law)."""
    return {
        "grow_steps": grow,
        "relax_steps": relax,
        "check_every": check,
        "min_settle_steps": min_settle,
        "max_settle_steps": max_settle,
        "s0": s0,
        "settle_tolerance": settle_tolerance,
        "damping": damping,
        "dt_test": dt_test,
        "capillary": int(cohesion.capillary),
        "vdw": int(cohesion.vdw),
    }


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
    gc: GenesisConfig,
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
    world_alpha_now[w] = gc.damping
    done = float(0.0)
    ratio = float(-1.0)
    if phase == 0:
        world_gravity_now[w] = 0.0
        world_radius_scale[w] = gc.s0 + (1.0 - gc.s0) * wp.min(1.0, float(ps) / float(wp.max(gc.grow_steps, 1)))
        if ps >= gc.grow_steps + gc.relax_steps:
            world_radius_scale[w] = 1.0
            done = 1.0
    else:
        world_gravity_now[w] = gravity
        if ps % gc.check_every == 0:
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
            if (ps >= gc.min_settle_steps and ratio < gc.settle_tolerance) or ps >= gc.max_settle_steps:
                done = 1.0
    return wp.vec2(done, ratio)


@wp.func
def start_test_law(
    w: int,
    gc: GenesisConfig,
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
    """Specimen made: the test's friction, local damping, cohesion and time step ``gc.dt_test`` [s] come on.

    Genesis ran at a longer step: without friction no shear mode bounds it.
    """
    world_mu_now[w] = world_mu[w]
    world_mu_wall_now[w] = world_mu_wall[w]
    world_alpha_now[w] = world_alpha[w]
    world_capillary[w] = gc.capillary
    world_vdw[w] = gc.vdw
    world_dt[w] = gc.dt_test
