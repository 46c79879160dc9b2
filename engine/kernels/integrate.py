"""Time integration (leapfrog, as PFC's central differences) with Cundall local damping."""

import warp as wp

from ..contact import particle_inertia, particle_mass
from .neighbors import needs_rebuild

wp.set_module_options({"enable_backward": False})  # no gradients are taken: skip compiling the adjoint kernels

RUNNING = wp.constant(0)
FAIL_NAN = wp.constant(1)
FAIL_ESCAPED = wp.constant(3)


@wp.func
def local_damping(f: float, v: float, alpha: float):
    """F - α|F| sign(v): Cundall's non-viscous damping, per component."""
    s = float(0.0)
    if v > 0.0:
        s = 1.0
    elif v < 0.0:
        s = -1.0
    return f - alpha * wp.abs(f) * s


@wp.kernel
def integrate_particles(
    particle_world: wp.array(dtype=int),
    particle_radius0: wp.array(dtype=float),
    particle_growth: wp.array(dtype=float),
    particle_f: wp.array(dtype=wp.vec2),
    particle_t: wp.array(dtype=float),
    world_status: wp.array(dtype=int),
    world_dt: wp.array(dtype=float),
    world_gravity_now: wp.array(dtype=float),
    world_alpha_now: wp.array(dtype=float),
    world_density: wp.array(dtype=float),
    world_thickness: wp.array(dtype=float),
    world_mass_model: wp.array(dtype=int),
    world_rotation: wp.array(dtype=int),
    world_radius_scale: wp.array(dtype=float),
    world_lo: wp.array(dtype=wp.vec2),
    world_hi: wp.array(dtype=wp.vec2),
    world_escape_remove: wp.array(dtype=int),
    particle_x_ref: wp.array(dtype=wp.vec2),
    particle_r_ref: wp.array(dtype=float),
    world_skin: wp.array(dtype=float),
    # outputs
    particle_active: wp.array(dtype=int),
    particle_x: wp.array(dtype=wp.vec2),
    particle_x_lo: wp.array(dtype=wp.vec2),
    particle_v: wp.array(dtype=wp.vec2),
    particle_w: wp.array(dtype=float),
    particle_radius: wp.array(dtype=float),
    world_rebuild_next: wp.array(dtype=int),
    world_fail: wp.array(dtype=int),
):
    i = wp.tid()
    w = particle_world[i]
    if world_status[w] != RUNNING or particle_active[i] == 0:
        return
    dt = world_dt[w]
    mm = world_mass_model[w]
    r_mass = particle_radius0[i] * particle_growth[i]
    m = particle_mass(r_mass, world_density[w], world_thickness[w], mm)
    inertia = particle_inertia(m, r_mass, mm)
    alpha = world_alpha_now[w]
    f = particle_f[i] + wp.vec2(0.0, -m * world_gravity_now[w])
    v = particle_v[i]
    fx = local_damping(f[0], v[0], alpha)
    fy = local_damping(f[1], v[1], alpha)
    v = v + wp.vec2(fx, fy) * (dt / m)
    # compensated (Kahan) position update: a step's displacement v·dt can be a few ulps of
    # a float32 coordinate (a 0.1 mm disc 0.35 mm from the origin moves 13 ulps a step at the
    # collision's default step), and rounding it the same way step after step biases the
    # overlap's rate by a few per cent. particle_x_lo carries what the last addition lost.
    x0 = particle_x[i]
    inc = v * dt - particle_x_lo[i]
    x = x0 + inc
    lost = (x - x0) - inc
    om = particle_w[i]
    if world_rotation[w] != 0:
        tq = local_damping(particle_t[i], om, alpha)
        om = om + tq * (dt / inertia)
    else:
        om = 0.0
    if not (wp.isfinite(x[0]) and wp.isfinite(x[1]) and wp.isfinite(v[0]) and wp.isfinite(v[1]) and wp.isfinite(om)):
        wp.atomic_max(world_fail, w, FAIL_NAN)
        return
    lo = world_lo[w]
    hi = world_hi[w]
    if x[0] < lo[0] or x[1] < lo[1] or x[0] > hi[0] or x[1] > hi[1]:
        if world_escape_remove[w] != 0:
            particle_active[i] = 0
        else:
            wp.atomic_max(world_fail, w, FAIL_ESCAPED)
    r = particle_radius0[i] * particle_growth[i] * world_radius_scale[w]
    particle_x[i] = x
    particle_x_lo[i] = lost
    particle_v[i] = v
    particle_w[i] = om
    particle_radius[i] = r
    # the next step's rebuild test, made here where x and r are at hand (nothing in the
    # engine moves or grows a particle between this kernel and the next step's neighbour
    # update; a host that writes positions asks for a rebuild: Simulator.rebuild_neighbors)
    if particle_active[i] != 0 and needs_rebuild(x, r, particle_x_ref[i], particle_r_ref[i], world_skin[w]):
        world_rebuild_next[w] = 1


def launch_integrate_particles(m, st, c) -> None:
    """Advance every particle of the running worlds by its world's step."""
    wp.launch(
        integrate_particles,
        m.particle_count,
        inputs=[
            m.particle_world,
            m.particle_radius0,
            c.particle_growth,
            st.particle_f,
            st.particle_t,
            st.world_status,
            c.world_dt,
            c.world_gravity_now,
            c.world_alpha_now,
            m.world_density,
            m.world_thickness,
            m.world_mass_model,
            m.world_rotation,
            c.world_radius_scale,
            m.world_lo,
            m.world_hi,
            m.world_escape_remove,
            st.particle_x_ref,
            st.particle_r_ref,
            m.world_skin,
        ],
        outputs=[
            st.particle_active,
            st.particle_x,
            st.particle_x_lo,
            st.particle_v,
            st.particle_w,
            st.particle_radius,
            st.world_rebuild_next,
            st.world_fail,
        ],
        device=m.device,
    )
