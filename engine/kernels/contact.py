"""Contact force evaluation, gathered per particle (no float atomics in the dynamics).

Each particle walks its own neighbour row and its world's walls. A pair is always
computed in canonical order (lower index first) and the result mirrored, so both
particles see bit-identical forces and keep identical copies of the shear history.
Wall reactions are summed with atomics: they are outputs, not dynamics.
"""

import warp as wp

from ..contact import (
    bridge_volume,
    capillary_force,
    dashpot_coefficient,
    linear_contact,
    maxwell_arm,
    normal_stiffness,
    particle_liquid,
    particle_mass,
    perp,
    power_law_spring,
    rolling_moment,
    rupture_distance,
    vdw_force,
)
from ..contact_tatara import CONTACT_TATARA, tatara_contact, tatara_wall_limit

wp.set_module_options({"enable_backward": False})  # no gradients are taken: skip compiling the adjoint kernels

RUNNING = wp.constant(0)
FAIL_OVERLAP = wp.constant(2)
WALL_SLOTS = wp.constant(4)


@wp.func
def closest_on_segment(p: wp.vec2, a: wp.vec2, b: wp.vec2):
    ab = b - a
    L2 = wp.dot(ab, ab)
    s = float(0.0)
    if L2 > 0.0:
        s = wp.clamp(wp.dot(p - a, ab) / L2, 0.0, 1.0)
    return a + s * ab


@wp.kernel
def eval_bridges(
    particle_world: wp.array(dtype=int),
    particle_active: wp.array(dtype=int),
    particle_x: wp.array(dtype=wp.vec2),
    particle_radius: wp.array(dtype=float),
    particle_nbridge: wp.array(dtype=int),
    world_status: wp.array(dtype=int),
    world_capillary: wp.array(dtype=int),
    world_water_content: wp.array(dtype=float),
    world_theta: wp.array(dtype=float),
    row_capacity: int,
    nbr_count: wp.array(dtype=int),
    nbr_index: wp.array(dtype=int),
    # outputs
    nbr_state: wp.array(dtype=int),
    particle_nbridge_next: wp.array(dtype=int),
):
    # first pass of the capillary law: which bridges live, and how many each particle
    # has (its liquid is shared among them). A bridge forms on contact and lives until
    # the gap exceeds the rupture distance, judged with the previous step's counts so
    # that both particles of a pair decide alike.
    i = wp.tid()
    w = particle_world[i]
    if world_status[w] != RUNNING or particle_active[i] == 0:
        return
    base = i
    stride = particle_world.shape[0]  # rows are stored slot-major: slot s of particle i at s*N + i (coalesced)
    cnt = int(0)
    if world_capillary[w] != 0:
        wc = world_water_content[w]
        theta = world_theta[w]
        for s in range(nbr_count[i]):
            j = nbr_index[base + s * stride]
            on = int(0)
            if particle_active[j] != 0:
                a = wp.min(i, j)
                b = wp.max(i, j)
                ra = particle_radius[a]
                rb = particle_radius[b]
                gap = wp.length(particle_x[b] - particle_x[a]) - ra - rb
                if gap < 0.0:
                    on = 1
                elif nbr_state[base + s * stride] != 0:
                    vb = bridge_volume(ra, rb, particle_nbridge[a], particle_nbridge[b], wc)
                    if gap <= rupture_distance(vb, theta):
                        on = 1
            nbr_state[base + s * stride] = on
            cnt += on
    particle_nbridge_next[i] = cnt


_PAIR_FORCES: dict = {}


def make_pair_force(extensions: bool):
    """The force law of one particle pair in contact (δ > 0), as a ``wp.func``.

    Shared by the walled contact kernel and the periodic cell's, so both apply one law.
    For the pair (a, b): ``n`` points from a to b, ``t = perp(n)``, ``vrel`` is the
    velocity of b's contact point relative to a's. The contact's history lives at ``slot``:
    its shear spring in ``nbr_shear`` [N], and, with the extensions, (rolling moment on a
    [N m], Maxwell arm force [N]) in ``nbr_aux``, read and updated here in the order the
    contact kernel always had (the register allocation follows it). Returns (force on a [N],
    shear force along t [N], rolling moment on a [N m]). ``extensions`` compiles in the
    model extensions (power-law spring, Maxwell arm, rolling resistance, adhesion, tatara).
    """
    if extensions in _PAIR_FORCES:
        return _PAIR_FORCES[extensions]

    @wp.func
    def pair_force(
        law: int,
        E: float,
        th: float,
        claw: int,
        nu: float,
        kn_ks: float,
        bn: float,
        bs: float,
        mu: float,
        dt: float,
        dashpot: int,
        expo: float,
        chi: float,
        tau: float,
        mu_r: float,
        adh: float,
        hist: bool,
        ra: float,
        rb: float,
        mc: float,
        delta: float,
        n: wp.vec2,
        t: wp.vec2,
        vrel: wp.vec2,
        wa: float,
        wb: float,
        slot: int,
        nbr_shear: wp.array(dtype=float),
        nbr_aux: wp.array(dtype=wp.vec2),
    ):
        kn = normal_stiffness(law, E, ra, rb, th)
        tat = wp.vec3(0.0, 0.0, 0.0)
        if wp.static(extensions):
            if claw == CONTACT_TATARA:
                tat = tatara_contact(delta, ra, rb, 0, E, nu, th)
                kn = tat[1]  # the tangent: the dashpot and the shear spring follow it
        ks = kn / kn_ks
        rate = -wp.dot(vrel, n)
        rr = ra * rb / (ra + rb)
        fel = kn * delta
        f1 = float(0.0)
        aux = wp.vec2(0.0, 0.0)
        if wp.static(extensions):
            fel = power_law_spring(kn, delta, expo, wp.min(ra, rb))
            if claw == CONTACT_TATARA:
                fel = tat[0]
            if hist:
                aux = nbr_aux[slot]
            # the Maxwell arm may relax to zero but never pulls a contact into tension
            f1 = wp.max(maxwell_arm(aux[1], chi * kn, rate, dt, tau), -fel)
        r = linear_contact(
            fel + f1,
            rate,
            wp.dot(vrel, t),
            nbr_shear[slot],
            kn,
            ks,
            dashpot_coefficient(bn, mc, kn),
            dashpot_coefficient(bs, mc, ks),
            mu,
            dt,
            dashpot,
        )
        nbr_shear[slot] = r[2]
        fa = -r[0] * n + r[1] * t
        mr = float(0.0)
        if wp.static(extensions):
            if hist:
                if mu_r > 0.0:
                    mr = rolling_moment(
                        aux[0], 2.25 * kn * mu_r * mu_r * rr * rr, (wa - wb) * dt, mu_r * rr * wp.max(r[0], 0.0)
                    )
                nbr_aux[slot] = wp.vec2(mr, f1)
            if adh > 0.0:
                fa += (adh * 2.0 * rr * th) * n
        return fa, r[1], mr

    _PAIR_FORCES[extensions] = pair_force
    return pair_force


@wp.func
def take_pair_shares(
    i: int,
    pair_f: wp.array(dtype=wp.vec2),
    pair_t: wp.array(dtype=float),
    pair_fsum: wp.array(dtype=float),
    pair_n: wp.array(dtype=int),
):
    """Particle i's shares of the pairs its lower-index partners computed (the pairs-once
    kernels), summed in their index order, i.e. its row's order; cleared for the next launch.
    Returns (force [N], torque [N m], force sum [N], contacts)."""
    f = pair_f[i]
    tq = pair_t[i]
    fsum = pair_fsum[i]
    nc = pair_n[i]
    pair_f[i] = wp.vec2(0.0, 0.0)
    pair_t[i] = 0.0
    pair_fsum[i] = 0.0
    pair_n[i] = 0
    return f, tq, fsum, nc


def _make_eval_contacts(extensions: bool, cohesion: bool, max_registers: int | None = None, pairs_once: bool = False):
    """The contact kernel, compiled with or without the model extensions and cohesion.

    Batches that use neither (the common case) run the variant without their code: the
    extra registers of the extended one cost ~40 % of the contact kernel's throughput on
    an H100. The kernel is bound by the latency of its neighbour gathers, so it gains from
    more resident threads: ``max_registers`` caps the registers per thread on CUDA.

    ``pairs_once`` (for the CPU): each pair's force is computed once, by its lower-index
    particle, which leaves the partner's share in the ``pair_*`` accumulators; the partner
    starts its sums from them (and clears them). This needs a launch's threads to run one
    after another in index order, as Warp's CPU backend runs them. Rows are sorted by
    partner, so a particle's sums then see the same terms in the same order as when it
    computes every pair itself: bit-identical, at about half the pair work. A row's slots
    for partners of lower index keep stale history, which only this variant would read
    (and does not): samplers read the lower particle's slot.
    """
    pair_force = make_pair_force(extensions)

    @wp.kernel(module="unique", enable_backward=False, cuda_max_registers=max_registers)
    def eval_contacts(
        particle_world: wp.array(dtype=int),
        particle_active: wp.array(dtype=int),
        particle_x: wp.array(dtype=wp.vec2),
        particle_v: wp.array(dtype=wp.vec2),
        particle_w: wp.array(dtype=float),
        particle_radius: wp.array(dtype=float),
        particle_radius0: wp.array(dtype=float),
        particle_growth: wp.array(dtype=float),
        world_status: wp.array(dtype=int),
        world_law: wp.array(dtype=int),
        world_modulus: wp.array(dtype=float),
        world_kn_ks: wp.array(dtype=float),
        world_beta_n: wp.array(dtype=float),
        world_beta_s: wp.array(dtype=float),
        world_mu_now: wp.array(dtype=float),
        world_mu_wall_now: wp.array(dtype=float),
        world_density: wp.array(dtype=float),
        world_thickness: wp.array(dtype=float),
        world_mass_model: wp.array(dtype=int),
        world_dashpot: wp.array(dtype=int),
        world_dt: wp.array(dtype=float),
        world_overlap_limit: wp.array(dtype=float),
        world_capillary: wp.array(dtype=int),
        world_water_content: wp.array(dtype=float),
        world_gamma: wp.array(dtype=float),
        world_theta: wp.array(dtype=float),
        world_vdw: wp.array(dtype=int),
        world_hamaker: wp.array(dtype=float),
        world_z0: wp.array(dtype=float),
        world_vdw_law: wp.array(dtype=int),
        world_wall_cohesion: wp.array(dtype=int),
        world_exponent: wp.array(dtype=float),
        world_tau: wp.array(dtype=float),
        world_relax_ratio: wp.array(dtype=float),
        world_mu_roll: wp.array(dtype=float),
        world_adhesion: wp.array(dtype=float),
        world_ext_on: wp.array(dtype=int),
        world_time_scale: wp.array(dtype=float),
        world_contact_law: wp.array(dtype=int),
        world_poisson: wp.array(dtype=float),
        world_wall_start: wp.array(dtype=int),
        world_wall_count: wp.array(dtype=int),
        wall_p0: wp.array(dtype=wp.vec2),
        wall_p1: wp.array(dtype=wp.vec2),
        wall_v: wp.array(dtype=wp.vec2),
        wall_active: wp.array(dtype=int),
        wall_mu: wp.array(dtype=float),
        row_capacity: int,
        nbr_count: wp.array(dtype=int),
        nbr_index: wp.array(dtype=int),
        nbr_state: wp.array(dtype=int),
        particle_nbridge_next: wp.array(dtype=int),
        # outputs
        nbr_shear: wp.array(dtype=float),
        nbr_aux: wp.array(dtype=wp.vec2),
        pw_id: wp.array(dtype=int),
        pw_shear: wp.array(dtype=float),
        pw_state: wp.array(dtype=int),
        pw_aux: wp.array(dtype=wp.vec2),
        particle_nbridge: wp.array(dtype=int),
        particle_f: wp.array(dtype=wp.vec2),
        particle_t: wp.array(dtype=float),
        particle_ncontact: wp.array(dtype=int),
        particle_fsum: wp.array(dtype=float),
        pair_f: wp.array(dtype=wp.vec2),
        pair_t: wp.array(dtype=float),
        pair_n: wp.array(dtype=int),
        pair_fsum: wp.array(dtype=float),
        wall_f: wp.array(dtype=wp.vec2),
        world_fail: wp.array(dtype=int),
    ):
        i = wp.tid()
        w = particle_world[i]
        f = wp.vec2(0.0, 0.0)
        tq = float(0.0)
        fsum = float(0.0)
        nc = int(0)
        if wp.static(pairs_once):
            f, tq, fsum, nc = take_pair_shares(i, pair_f, pair_t, pair_fsum, pair_n)
        if world_status[w] != RUNNING or particle_active[i] == 0:
            return
        law = world_law[w]
        E = world_modulus[w]
        th = world_thickness[w]
        rho = world_density[w]
        mm = world_mass_model[w]
        dt = world_dt[w]
        bn = world_beta_n[w]
        bs = world_beta_s[w]
        kn_ks = world_kn_ks[w]
        dashpot = world_dashpot[w]
        olim = world_overlap_limit[w]
        # cohesion laws, compiled out (constant off) for batches where no world uses them
        cap = int(0)
        vdw = int(0)
        coh_walls = int(0)
        wc = float(0.0)
        gamma = float(0.0)
        theta = float(0.0)
        hamaker = float(0.0)
        z0 = float(0.0)
        vdw_law = int(0)
        if wp.static(cohesion):
            cap = world_capillary[w]
            vdw = world_vdw[w]
            coh_walls = world_wall_cohesion[w]
            wc = world_water_content[w]
            gamma = world_gamma[w]
            theta = world_theta[w]
            hamaker = world_hamaker[w]
            z0 = world_z0[w]
            vdw_law = world_vdw_law[w]
        # model extensions, held off (ext_on = 0) while a scenario makes its specimen
        expo = float(1.0)
        tau = float(0.0)
        mu_r = float(0.0)
        adh = float(0.0)
        chi = float(0.0)
        if wp.static(extensions):
            if world_ext_on[w] != 0:
                expo = world_exponent[w]
                tau = world_tau[w] * world_time_scale[w]
                mu_r = world_mu_roll[w]
                adh = world_adhesion[w]
            chi = world_relax_ratio[w]
        hist = tau > 0.0 or mu_r > 0.0
        # large-deformation law (contact_law=tatara): compiled into the extended kernel only
        claw = int(0)
        nu = float(0.0)
        if wp.static(extensions):
            claw = world_contact_law[w]
            nu = world_poisson[w]

        xi = particle_x[i]
        ri = particle_radius[i]
        mi = particle_mass(particle_radius0[i] * particle_growth[i], rho, th, mm)

        base = i
        stride = particle_world.shape[0]  # rows are stored slot-major: slot s of particle i at s*N + i (coalesced)
        mu = world_mu_now[w]
        vi = particle_v[i]
        wi = particle_w[i]
        nbi = int(0)
        if wp.static(cohesion):
            nbi = particle_nbridge_next[i]
        for s in range(nbr_count[i]):
            slot = base + s * stride
            j = nbr_index[slot]
            if wp.static(pairs_once):
                if j < i:
                    continue  # computed by j, whose share is already in f
            if particle_active[j] == 0:
                continue
            # canonical order a < b, so both particles of a pair compute bit-identical
            # values; i's own data is loaded once, j's only as far as the pair needs it
            xj = particle_x[j]
            rj = particle_radius[j]
            xa = xi
            xb = xj
            ra = ri
            rb = rj
            if j < i:
                xa = xj
                xb = xi
                ra = rj
                rb = ri
            d = xb - xa
            dist = wp.length(d)
            if dist <= 0.0:
                continue
            delta = ra + rb - dist
            n = d / dist
            fa = wp.vec2(0.0, 0.0)
            if delta > 0.0:
                t = perp(n)
                vj = particle_v[j]
                wj = particle_w[j]
                mj = particle_mass(particle_radius0[j] * particle_growth[j], rho, th, mm)
                va = vi
                vbb = vj
                wa = wi
                wb = wj
                ma = mi
                mb = mj
                if j < i:
                    va = vj
                    vbb = vi
                    wa = wj
                    wb = wi
                    ma = mj
                    mb = mi
                vrel = vbb - va - (wa * ra + wb * rb) * t
                mc = ma * mb / (ma + mb)
                fa, fs, mr = pair_force(
                    law, E, th, claw, nu, kn_ks, bn, bs, mu, dt, dashpot, expo, chi, tau, mu_r, adh, hist,
                    ra, rb, mc, delta, n, t, vrel, wa, wb, slot, nbr_shear, nbr_aux,
                )  # fmt: skip
                tq += ri * fs
                if wp.static(extensions):
                    if hist:
                        if i < j:
                            tq += mr
                        else:
                            tq -= mr
                nc += 1
                if wp.static(pairs_once):
                    # the partner's share, in the order its own pass would add it (j > i)
                    tj = pair_t[j] + rj * fs
                    if wp.static(extensions):
                        if hist:
                            tj = tj - mr
                    pair_t[j] = tj
                    pair_n[j] = pair_n[j] + 1
                if delta > olim * wp.min(ra, rb):
                    wp.atomic_max(world_fail, w, FAIL_OVERLAP)
            else:
                nbr_shear[slot] = 0.0
                if wp.static(extensions):
                    if hist:
                        nbr_aux[slot] = wp.vec2(0.0, 0.0)
            # cohesion pulls a towards b (+n); zero unless switched on for this world
            if cap != 0 and nbr_state[slot] != 0:
                nba = nbi
                nbb = particle_nbridge_next[j]
                if j < i:
                    nba = nbb
                    nbb = nbi
                vb = bridge_volume(ra, rb, nba, nbb, wc)
                fa += capillary_force(-delta, ra, rb, vb, gamma, theta) * n
            if vdw != 0:
                fa += vdw_force(-delta, ra, rb, hamaker, z0, vdw_law) * n
            if i < j:
                f += fa
            else:
                f -= fa
            fsum += wp.length(fa)
            if wp.static(pairs_once):
                pair_f[j] = pair_f[j] - fa
                pair_fsum[j] = pair_fsum[j] + wp.length(fa)

        # walls: a wall contact is a pair with a mirror particle of the same radius
        mu_w = world_mu_wall_now[w]
        # only cohesion acts across a gap: without it at the walls, a wall out of reach is skipped
        contact_only = coh_walls == 0 or (cap == 0 and vdw == 0)
        pbase = i
        touched = int(0)
        ws = world_wall_start[w]
        for k in range(world_wall_count[w]):
            wid = ws + k
            if wall_active[wid] == 0:
                continue
            p0 = wall_p0[wid]
            p1 = wall_p1[wid]
            if contact_only:
                # farther than its radius from the segment's bounding box, a disc cannot touch the
                # segment: skip the exact test below (the 1 % margin is far above its float32 rounding)
                m = 1.01 * ri
                if (
                    xi[0] < wp.min(p0[0], p1[0]) - m
                    or xi[0] > wp.max(p0[0], p1[0]) + m
                    or xi[1] < wp.min(p0[1], p1[1]) - m
                    or xi[1] > wp.max(p0[1], p1[1]) + m
                ):
                    continue
            c = closest_on_segment(xi, p0, p1)
            d = c - xi
            dist = wp.length(d)
            if dist <= 0.0:
                continue
            delta = ri - dist
            # a wall out of reach needs no slot bookkeeping: only cohesion acts across a gap
            if delta <= 0.0 and contact_only:
                continue
            n = d / dist
            slot = int(-1)
            free = int(-1)
            for q in range(WALL_SLOTS):
                if pw_id[pbase + q * stride] == wid:
                    slot = q
                if pw_id[pbase + q * stride] < 0 and free < 0:
                    free = q
            # wall bridges hold the particle's share of liquid; the wall brings none
            bridge = int(0)
            vbw = float(0.0)
            if cap != 0 and coh_walls != 0:
                vbw = particle_liquid(ri, wc) / float(wp.max(particle_nbridge_next[i], 1))
                if delta > 0.0:
                    bridge = 1
                elif slot >= 0:
                    if pw_state[pbase + slot * stride] != 0 and -delta <= rupture_distance(vbw, theta):
                        bridge = 1
            fv = float(0.0)
            if vdw != 0 and coh_walls != 0:
                fv = vdw_force(-delta, ri, ri, hamaker, z0, vdw_law)
            if delta <= 0.0 and bridge == 0 and fv == 0.0:
                continue
            old = float(0.0)
            aux = wp.vec2(0.0, 0.0)
            if slot >= 0:
                old = pw_shear[pbase + slot * stride]
                if wp.static(extensions):
                    if hist:
                        aux = pw_aux[pbase + slot * stride]
            else:
                slot = free
            fw = fv * n
            spring = float(0.0)
            aux_new = wp.vec2(0.0, 0.0)
            if delta > 0.0:
                t = perp(n)
                vrel = wall_v[wid] - particle_v[i] - (particle_w[i] * ri) * t
                kn = normal_stiffness(law, E, ri, ri, th)
                tat = wp.vec3(0.0, 0.0, 0.0)
                wlim = olim
                if wp.static(extensions):
                    if claw == CONTACT_TATARA:
                        tat = tatara_contact(delta, ri, ri, 1, E, nu, th)
                        kn = tat[1]
                        wlim = tatara_wall_limit(olim)
                ks = kn / kn_ks
                rate = -wp.dot(vrel, n)
                fel = kn * delta
                f1 = float(0.0)
                mu_this = mu_w
                if wp.static(extensions):
                    fel = power_law_spring(kn, delta, expo, ri)
                    if claw == CONTACT_TATARA:
                        fel = tat[0]
                    f1 = wp.max(maxwell_arm(aux[1], chi * kn, rate, dt, tau), -fel)
                    if wall_mu[wid] >= 0.0:
                        mu_this = wall_mu[wid]
                r = linear_contact(
                    fel + f1,
                    rate,
                    wp.dot(vrel, t),
                    old,
                    kn,
                    ks,
                    dashpot_coefficient(bn, mi, kn),
                    dashpot_coefficient(bs, mi, ks),
                    mu_this,
                    dt,
                    dashpot,
                )
                spring = r[2]
                fw += -r[0] * n + r[1] * t
                tq += ri * r[1]
                if wp.static(extensions):
                    mr = float(0.0)
                    if mu_r > 0.0:
                        rw = ri  # rolling on a flat wall: R_r = R (R_aR_b/(R_a+R_b) with R_b → ∞)
                        mr = rolling_moment(
                            aux[0], 2.25 * kn * mu_r * mu_r * rw * rw, particle_w[i] * dt, mu_r * rw * wp.max(r[0], 0.0)
                        )
                        tq += mr
                    aux_new = wp.vec2(mr, f1)
                nc += 1
                if delta > wlim * ri:
                    wp.atomic_max(world_fail, w, FAIL_OVERLAP)
            if bridge != 0:
                fw += capillary_force(-delta, ri, ri, vbw, gamma, theta) * n
            if slot >= 0:
                pw_id[pbase + slot * stride] = wid
                pw_shear[pbase + slot * stride] = spring
                pw_state[pbase + slot * stride] = bridge
                if wp.static(extensions):
                    if hist:
                        pw_aux[pbase + slot * stride] = aux_new
                touched = touched | (1 << slot)
            f += fw
            fsum += wp.length(fw)
            wp.atomic_add(wall_f, wid, -fw)
        for q in range(WALL_SLOTS):
            # clear only slots that still hold a wall this particle left (saves the stores)
            if (touched & (1 << q)) == 0 and pw_id[pbase + q * stride] >= 0:
                pw_id[pbase + q * stride] = -1
                pw_shear[pbase + q * stride] = 0.0
                pw_state[pbase + q * stride] = 0
                if wp.static(extensions):
                    if hist:
                        pw_aux[pbase + q * stride] = wp.vec2(0.0, 0.0)
        # the bridge counts of this step become the next step's "previous" counts
        if wp.static(cohesion):
            particle_nbridge[i] = particle_nbridge_next[i]

        particle_f[i] = f
        particle_t[i] = tq
        particle_ncontact[i] = nc
        particle_fsum[i] = fsum

    return eval_contacts


eval_contacts = _make_eval_contacts(True, True)
eval_contacts_cohesive = _make_eval_contacts(False, True)
# 87 registers uncapped on sm_90 (two 256-thread blocks per SM), four blocks at 64: the
# gather-bound kernel gains from the resident threads (docs/performance.md, the register cap)
eval_contacts_plain = _make_eval_contacts(False, False, max_registers=64)

_PAIRS_ONCE: dict[tuple[bool, bool], wp.Kernel] = {}
PAIRS_ONCE_ON_CPU = True  # tests turn it off to compare both variants


def pairs_once_on(device) -> bool:
    """Whether ``device`` runs the pairs-once kernels: the CPU, whose threads run in index order."""
    return PAIRS_ONCE_ON_CPU and wp.get_device(device).is_cpu


def contact_kernel(extensions: bool, cohesion: bool, device, pairs_once: bool | None = None):
    """The contact kernel variant for a batch on ``device``.

    ``extensions`` and ``cohesion`` as in :func:`_make_eval_contacts` (the extensions come
    with cohesion compiled in). ``pairs_once`` defaults to the CPU, whose threads run in
    index order; CUDA's run in any order, so there each particle computes all its pairs.
    """
    once = pairs_once_on(device) if pairs_once is None else pairs_once
    cohesion = cohesion or extensions
    if not once:
        return eval_contacts if extensions else eval_contacts_cohesive if cohesion else eval_contacts_plain
    key = (extensions, cohesion)
    if key not in _PAIRS_ONCE:
        _PAIRS_ONCE[key] = _make_eval_contacts(extensions, cohesion, pairs_once=True)
    return _PAIRS_ONCE[key]


def launch_eval_bridges(m, st, c) -> None:
    """Which capillary bridges exist this step (formation on contact, rupture past their distance)."""
    wp.launch(
        eval_bridges,
        m.particle_count,
        inputs=[
            m.particle_world,
            st.particle_active,
            st.particle_x,
            st.particle_radius,
            st.particle_nbridge,
            st.world_status,
            c.world_capillary,
            m.world_water_content,
            m.world_theta,
            m.row_capacity,
            st.nbr_count,
            st.nbr_index,
        ],
        outputs=[st.nbr_state, st.particle_nbridge_next],
        device=m.device,
    )


def launch_eval_contacts(kernel, m, st, c) -> None:
    """Contact, cohesion and wall forces on every particle with ``kernel`` (:func:`contact_kernel`)."""
    wp.launch(
        kernel,
        m.particle_count,
        inputs=[
            m.particle_world,
            st.particle_active,
            st.particle_x,
            st.particle_v,
            st.particle_w,
            st.particle_radius,
            m.particle_radius0,
            c.particle_growth,
            st.world_status,
            m.world_law,
            m.world_modulus,
            m.world_kn_ks,
            m.world_beta_n,
            m.world_beta_s,
            c.world_mu_now,
            c.world_mu_wall_now,
            m.world_density,
            m.world_thickness,
            m.world_mass_model,
            m.world_dashpot,
            c.world_dt,
            m.world_overlap_limit,
            c.world_capillary,
            m.world_water_content,
            m.world_gamma,
            m.world_theta,
            c.world_vdw,
            m.world_hamaker,
            m.world_z0,
            m.world_vdw_law,
            m.world_wall_cohesion,
            m.world_exponent,
            m.world_tau,
            m.world_relax_ratio,
            m.world_mu_roll,
            m.world_adhesion,
            c.world_ext_on,
            c.world_time_scale,
            m.world_contact_law,
            m.world_poisson,
            m.world_wall_start,
            m.world_wall_count,
            c.wall_p0,
            c.wall_p1,
            c.wall_v,
            c.wall_active,
            c.wall_mu,
            m.row_capacity,
            st.nbr_count,
            st.nbr_index,
            st.nbr_state,
            st.particle_nbridge_next,
        ],
        outputs=[
            st.nbr_shear,
            st.nbr_aux,
            st.pw_id,
            st.pw_shear,
            st.pw_state,
            st.pw_aux,
            st.particle_nbridge,
            st.particle_f,
            st.particle_t,
            st.particle_ncontact,
            st.particle_fsum,
            st.pair_f,
            st.pair_t,
            st.pair_n,
            st.pair_fsum,
            st.wall_f,
            st.world_fail,
        ],
        device=m.device,
    )
