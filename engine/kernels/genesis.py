"""Specimen genesis on the device, shared by every scenario that makes a packing.

Phase 0 grows the radii from the start scale s0 to full size (then relaxes), without
gravity; phase 1 settles under gravity until the mean unbalanced force is a small
fraction of the mean weight. Both run dry and frictionless, with strong local damping:
only the end state matters (SPEC §5). Scenarios call :func:`genesis_phase` from their
per-world kernels and take over once it reports the settle finished.
"""

import warp as wp

from ..contact import particle_mass
from .views import MaterialArrays, ParticleArrays, PhaseArrays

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
def unbalanced_force_ratio(w: int, parts: ParticleArrays, mat: MaterialArrays, gravity: float):
    """Σ|F_i + m_i g| / Σ m_i g over world ``w``'s active particles at gravity ``gravity`` [-]: 0 at static equilibrium."""
    start = parts.start[w]
    density = mat.density[w]
    thickness = mat.thickness[w]
    mass_model = mat.mass_model[w]
    unbal = float(0.0)
    weight = float(0.0)
    for k in range(parts.count[w]):
        i = start + k
        if parts.active[i] != 0:
            m = particle_mass(parts.radius0[i] * parts.growth[i], density, thickness, mass_model)
            unbal += wp.length(parts.f[i] + wp.vec2(0.0, -m * gravity))
            weight += m * gravity
    return unbal / wp.max(weight, 1e-30)


@wp.func
def genesis_phase(
    w: int, phase: int, ps: int, gc: GenesisConfig, parts: ParticleArrays, mat: MaterialArrays, ctl: PhaseArrays
):
    """One step of phase 0 (grow) or 1 (settle) for world ``w`` at phase step ``ps``.

    Returns (1 if the phase ended this step else 0, the unbalanced-force ratio when it
    was evaluated this step, else -1).
    """
    ctl.capillary[w] = 0
    ctl.vdw[w] = 0
    ctl.mu_now[w] = 0.0
    ctl.mu_wall_now[w] = 0.0
    ctl.alpha_now[w] = gc.damping
    done = float(0.0)
    ratio = float(-1.0)
    if phase == 0:
        ctl.gravity_now[w] = 0.0
        ctl.radius_scale[w] = gc.s0 + (1.0 - gc.s0) * wp.min(1.0, float(ps) / float(wp.max(gc.grow_steps, 1)))
        if ps >= gc.grow_steps + gc.relax_steps:
            ctl.radius_scale[w] = 1.0
            done = 1.0
    else:
        gravity = mat.gravity[w]
        ctl.gravity_now[w] = gravity
        if ps % gc.check_every == 0:
            ratio = unbalanced_force_ratio(w, parts, mat, gravity)
            if (ps >= gc.min_settle_steps and ratio < gc.settle_tolerance) or ps >= gc.max_settle_steps:
                done = 1.0
    return wp.vec2(done, ratio)


@wp.func
def start_test_law(w: int, gc: GenesisConfig, mat: MaterialArrays, ctl: PhaseArrays):
    """Specimen made: the test's friction, local damping, cohesion and time step ``gc.dt_test`` [s] come on.

    Genesis ran at a longer step: without friction no shear mode bounds it.
    """
    ctl.mu_now[w] = mat.mu[w]
    ctl.mu_wall_now[w] = mat.mu_wall[w]
    ctl.alpha_now[w] = mat.alpha[w]
    ctl.capillary[w] = gc.capillary
    ctl.vdw[w] = gc.vdw
    ctl.dt[w] = gc.dt_test
