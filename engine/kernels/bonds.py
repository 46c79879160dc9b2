"""Parallel bonds on the device: formation, forces and breakage (the law: engine/bonds.py).

Launched by the solver after the contact kernel when a batch has bonds: the bond forces add
to the contact forces each grain has gathered. A bond lives in the rows of both its grains;
both copies are computed from the same inputs in canonical order (lower index a first), so
they stay bit-identical, break in the same step, and each grain adds its own share without
atomics. Only the lower copy counts a formation or a break (integer atomics: exact).
"""

import warp as wp

from ..contact import perp

wp.set_module_options({"enable_backward": False})  # no gradients are taken: skip compiling the adjoint kernels

RUNNING = wp.constant(0)
FAIL_BOND_OVERFLOW = wp.constant(7)
FORM_REQUESTED = wp.constant(1)
FORMED = wp.constant(2)


@wp.kernel
def form_bonds(
    particle_world: wp.array(dtype=int),
    particle_active: wp.array(dtype=int),
    particle_x: wp.array(dtype=wp.vec2),
    particle_radius: wp.array(dtype=float),
    world_status: wp.array(dtype=int),
    world_bond_form: wp.array(dtype=int),
    world_bond_modulus: wp.array(dtype=float),
    world_bond_gap: wp.array(dtype=float),
    nbr_count: wp.array(dtype=int),
    nbr_index: wp.array(dtype=int),
    bond_slots: int,
    # outputs
    bond_count: wp.array(dtype=int),
    bond_partner: wp.array(dtype=int),
    bond_intact: wp.array(dtype=int),
    bond_rest: wp.array(dtype=float),
    bond_shear: wp.array(dtype=float),
    bond_moment: wp.array(dtype=float),
    world_bonds_formed: wp.array(dtype=int),
    world_fail: wp.array(dtype=int),
):
    # a bond between every pair of this step's neighbour row within the bond gap (the row is
    # sorted by partner, so a grain's bonds are too), unstressed: its rest distance is today's
    i = wp.tid()
    w = particle_world[i]
    if world_status[w] != RUNNING or world_bond_form[w] != FORM_REQUESTED or world_bond_modulus[w] <= 0.0:
        return
    if particle_active[i] == 0:
        return
    stride = particle_world.shape[0]
    xi = particle_x[i]
    ri = particle_radius[i]
    gap = world_bond_gap[w]
    cnt = int(0)
    for s in range(nbr_count[i]):
        j = nbr_index[i + s * stride]
        if particle_active[j] == 0:
            continue
        dist = wp.length(particle_x[j] - xi)
        if dist - ri - particle_radius[j] > gap:
            continue
        if cnt >= bond_slots:
            # the partner keeps its copy: a one-sided bond would not conserve momentum
            wp.atomic_max(world_fail, w, FAIL_BOND_OVERFLOW)
            break
        slot = i + cnt * stride
        bond_partner[slot] = j
        bond_intact[slot] = 1
        # both copies hold the distance computed in canonical order (the same float32 value)
        a = wp.min(i, j)
        b = wp.max(i, j)
        bond_rest[slot] = wp.length(particle_x[b] - particle_x[a])
        bond_shear[slot] = 0.0
        bond_moment[slot] = 0.0
        cnt += 1
        if i < j:
            wp.atomic_add(world_bonds_formed, w, 1)
    bond_count[i] = cnt


@wp.kernel
def finish_bond_forming(world_status: wp.array(dtype=int), world_bond_form: wp.array(dtype=int)):
    w = wp.tid()
    if world_bond_form[w] == FORM_REQUESTED and world_status[w] == RUNNING:
        world_bond_form[w] = FORMED


@wp.kernel
def eval_bonds(
    particle_world: wp.array(dtype=int),
    particle_active: wp.array(dtype=int),
    particle_x: wp.array(dtype=wp.vec2),
    particle_v: wp.array(dtype=wp.vec2),
    particle_w: wp.array(dtype=float),
    particle_radius: wp.array(dtype=float),
    world_status: wp.array(dtype=int),
    world_thickness: wp.array(dtype=float),
    world_dt: wp.array(dtype=float),
    world_bond_modulus: wp.array(dtype=float),
    world_bond_ratio: wp.array(dtype=float),
    world_bond_tensile: wp.array(dtype=float),
    world_bond_shear_strength: wp.array(dtype=float),
    world_bond_radius_factor: wp.array(dtype=float),
    bond_count: wp.array(dtype=int),
    bond_partner: wp.array(dtype=int),
    # outputs
    bond_intact: wp.array(dtype=int),
    bond_rest: wp.array(dtype=float),
    bond_shear: wp.array(dtype=float),
    bond_moment: wp.array(dtype=float),
    particle_f: wp.array(dtype=wp.vec2),
    particle_t: wp.array(dtype=float),
    world_bonds_broken: wp.array(dtype=int),
):
    i = wp.tid()
    w = particle_world[i]
    if world_status[w] != RUNNING or particle_active[i] == 0:
        return
    nb = bond_count[i]
    if nb == 0:
        return
    stride = particle_world.shape[0]
    th = world_thickness[w]
    dt = world_dt[w]
    ebar = world_bond_modulus[w]
    ratio = world_bond_ratio[w]
    sig_c = world_bond_tensile[w]
    tau_c = world_bond_shear_strength[w]
    lam = world_bond_radius_factor[w]
    f = wp.vec2(0.0, 0.0)
    tq = float(0.0)
    for s in range(nb):
        slot = i + s * stride
        if bond_intact[slot] == 0:
            continue
        j = bond_partner[slot]
        if particle_active[j] == 0:
            # its partner left the domain (removed): the bond went with it; counted by the
            # copy that is left, the only one that still runs
            bond_intact[slot] = 0
            wp.atomic_add(world_bonds_broken, w, 1)
            continue
        a = wp.min(i, j)
        b = wp.max(i, j)
        xa = particle_x[a]
        xb = particle_x[b]
        ra = particle_radius[a]
        rb = particle_radius[b]
        d = xb - xa
        dist = wp.length(d)
        if dist <= 0.0:
            continue
        n = d / dist
        t = perp(n)
        wa = particle_w[a]
        wb = particle_w[b]
        # b's surface point relative to a's (the contact kernel's convention, engine/contact.py)
        vrel = particle_v[b] - particle_v[a] - (wa * ra + wb * rb) * t
        rbar = lam * wp.min(ra, rb)
        area = 2.0 * rbar * th
        inertia = 2.0 / 3.0 * rbar * rbar * rbar * th
        kn = ebar / (ra + rb)
        ks = kn / ratio
        fn = kn * area * (dist - bond_rest[slot])  # tension > 0
        fs = bond_shear[slot] + ks * area * wp.dot(vrel, t) * dt  # on a along t: b's slip drags a with it
        mom = bond_moment[slot] + kn * inertia * (wb - wa) * dt  # on a: b's relative spin turns a with it
        sigma = fn / area + wp.abs(mom) * rbar / inertia
        tau = wp.abs(fs) / area
        if sigma >= sig_c or tau >= tau_c:
            bond_intact[slot] = 0
            bond_shear[slot] = 0.0
            bond_moment[slot] = 0.0
            if i == a:
                wp.atomic_add(world_bonds_broken, w, 1)
            continue
        bond_shear[slot] = fs
        bond_moment[slot] = mom
        fa = fn * n + fs * t
        # the shear force acts at each grain's surface point: torque R fs on both (as contacts)
        if i == a:
            f += fa
            tq += ra * fs + mom
        else:
            f -= fa
            tq += rb * fs - mom
    particle_f[i] = particle_f[i] + f
    particle_t[i] = particle_t[i] + tq


def launch_bonds(m, st, c, bd) -> None:
    """The bond launches of one step (after the contact kernel, before the integrator)."""
    N, W = m.particle_count, m.world_count
    device = m.device
    wp.launch(
        form_bonds,
        N,
        inputs=[
            m.particle_world,
            st.particle_active,
            st.particle_x,
            st.particle_radius,
            st.world_status,
            bd.world_form,
            bd.world_modulus,
            bd.world_gap,
            st.nbr_count,
            st.nbr_index,
            bd.slots,
        ],
        outputs=[
            bd.count,
            bd.partner,
            bd.intact,
            bd.rest,
            bd.shear,
            bd.moment,
            bd.world_formed,
            st.world_fail,
        ],
        device=device,
    )
    wp.launch(finish_bond_forming, W, inputs=[st.world_status], outputs=[bd.world_form], device=device)
    wp.launch(
        eval_bonds,
        N,
        inputs=[
            m.particle_world,
            st.particle_active,
            st.particle_x,
            st.particle_v,
            st.particle_w,
            st.particle_radius,
            st.world_status,
            m.world_thickness,
            c.world_dt,
            bd.world_modulus,
            bd.world_ratio,
            bd.world_tensile,
            bd.world_shear_strength,
            bd.world_radius_factor,
            bd.count,
            bd.partner,
        ],
        outputs=[
            bd.intact,
            bd.rest,
            bd.shear,
            bd.moment,
            st.particle_f,
            st.particle_t,
            bd.world_broken,
        ],
        device=device,
    )
