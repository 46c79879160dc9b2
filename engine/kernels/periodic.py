"""Kernels of the periodic cell (scenario ``periodic``): a representative volume without walls.

Each world is a cell with matrix h = [[Lx, xy], [0, Ly]] (columns: the cell's edge vectors);
a particle is stored by its reduced coordinates s ∈ [0, 1)² (x = h s, float64, so a step's
tiny displacement is not lost to float32 rounding of a coordinate) and its *fluctuating*
velocity u = v - L x, L the cell's velocity gradient (ḣ = L h). Changing h moves every
particle affinely; a pair's branch vector is the minimum image d = h (Δs - round(Δs)),
and its relative velocity adds the image's affine velocity L d (YADE's ``Cell`` with
``homoDeform``; LAMMPS ``fix deform`` with ``remap v``; Lees-Edwards for the shear tilt).
Stress from every contact: σ_ij = (1/(A t)) Σ_c f_i l_j, f the force on the pair's second
particle, l the branch vector from the first to it (compression positive).

Layout (Model / State / Control): ``PeriodicLaw`` and ``PeriodicConfig`` hold what a world
keeps for the run, ``CellControl`` what the world's own update drives (velocity gradient,
friction, damping, step), ``PeriodicProgress`` the world's phase and its test's references;
particle state is in plain arrays.
"""

import warp as wp

from ..contact import particle_inertia, particle_mass, perp
from .contact import make_pair_force, take_pair_shares
from .integrate import local_damping

wp.set_module_options({"enable_backward": False})  # no gradients are taken: skip compiling the adjoint kernels

RUNNING = wp.constant(0)
FAIL_NAN = wp.constant(1)
FAIL_OVERLAP = wp.constant(2)
FAIL_ROW_OVERFLOW = wp.constant(4)  # model.FAIL_REASONS[4]
FAIL_STEP_LIMIT = wp.constant(6)

GROW = wp.constant(0)
ISO = wp.constant(1)
BALANCE = wp.constant(2)
LOAD = wp.constant(3)

LOAD_OEDOMETRIC = wp.constant(0)
LOAD_BIAXIAL = wp.constant(1)
LOAD_SHEAR = wp.constant(2)


@wp.struct
class PeriodicLaw:
    """Model: one world's contact law and particle material (SI units)."""

    law: int
    modulus: float
    thickness: float
    density: float
    mass_model: int
    rotation: int
    kn_ks: float
    beta_n: float
    beta_s: float
    dashpot: int
    contact_law: int
    poisson: float
    friction: float
    local_damping: float
    exponent: float
    relaxation_time: float
    relax_ratio: float
    rolling_friction: float
    adhesion: float
    overlap_limit: float


@wp.struct
class PeriodicConfig:
    """Model: one world's test (SI units)."""

    loading: int
    strain_rate: float  # test strain rate used [1/s] (after any quasi-static speed-up)
    confining: float  # servo target [Pa]
    max_strain: float
    d_strain: float  # strain between curve samples
    samples: int
    s0: float  # radius scale at the start of growth
    grow_steps: int
    min_phase_steps: int  # a servo phase lasts at least this many steps
    max_phase_steps: int  # and at most this many (then the test starts as it stands)
    dt_test: float
    tolerance: float  # servo's relative stress error that ends a servo phase
    unbalanced: float  # unbalanced force ratio that ends a servo phase
    servo_time: float  # the servo's time constant [s]
    servo_rate: float  # the servo's largest strain rate [1/s]
    stiffness: float  # affine stiffness estimate k_n/t [Pa] (the servo's scale)
    skin: float  # Verlet skin [m]
    reach: float  # largest contact distance 2 r_max [m]
    first: int  # index of the world's first particle
    count: int  # its particle count
    max_steps: int
    genesis_only: int  # 1: the world stops as its frictionless genesis ends (a packing to save)


@wp.struct
class CellControl:
    """Control: what a world's update drives for the next step."""

    L: wp.mat22d  # velocity gradient [1/s], upper triangular
    mu: float
    alpha: float
    dt: float
    ext_on: int
    radius_scale: float
    time_scale: float  # factor on physical relaxation times under a quasi-static speed-up


@wp.struct
class PeriodicProgress:
    """State: a world's phase and its test's references."""

    phase: int
    phase_step: int
    step: int
    time: float
    sample: int
    h0: wp.mat22d  # cell at the start of the test
    unbalanced: float
    stress_error: float  # servo error at the end of the last servo phase [-]
    porosity: float
    coordination: float
    overlap_max: float  # largest overlap / smaller radius while loading
    rebuilds: int  # neighbour row rebuilds so far


@wp.struct
class CurveSample:
    strain: float
    sxx: float
    syy: float
    sxy: float
    syx: float
    volumetric: float  # 1 - A/A0, compression positive
    time: float


@wp.func
def min_image(ds: wp.vec2d, h: wp.mat22d):
    """Branch vector [m] of the nearest image of a reduced separation ``ds``."""
    return h * wp.vec2d(ds[0] - wp.round(ds[0]), ds[1] - wp.round(ds[1]))


@wp.func
def to_f32(d: wp.vec2d):
    return wp.vec2(float(d[0]), float(d[1]))


ROW_CAPACITY = wp.constant(16)  # the most partners a disc's row holds
row_int = wp.types.vector(length=16, dtype=int)
row_float = wp.types.vector(length=16, dtype=float)


@wp.kernel
def rebuild_periodic_rows(
    particle_world: wp.array(dtype=int),
    particle_s: wp.array(dtype=wp.vec2d),
    particle_radius: wp.array(dtype=float),
    world_status: wp.array(dtype=int),
    world_rebuild: wp.array(dtype=int),
    cfg: wp.array(dtype=PeriodicConfig),
    cell_h: wp.array(dtype=wp.mat22d),
    # outputs
    nbr_count: wp.array(dtype=int),
    nbr_index: wp.array(dtype=int),
    nbr_shear: wp.array(dtype=float),
    nbr_aux: wp.array(dtype=wp.vec2),
    particle_s_ref: wp.array(dtype=wp.vec2d),
    particle_r_ref: wp.array(dtype=float),
    cell_h_ref: wp.array(dtype=wp.mat22d),
    world_fail: wp.array(dtype=int),
):
    # all pairs of the world within r_i + r_j + skin (a few hundred discs a world: the
    # O(n²) scan of a rebuild costs less than a grid's binning at this size), in index
    # order, so the force sum's order depends on the world's own particles only. A disc
    # reads only its own old row and the others' positions, so it rewrites its row in place.
    i = wp.tid()
    w = particle_world[i]
    if world_status[w] != RUNNING or world_rebuild[w] == 0:
        return
    c = cfg[w]
    h = cell_h[w]
    N = particle_world.shape[0]
    si = particle_s[i]
    ri = particle_radius[i]
    idx = row_int()
    shear = row_float()
    aux0 = row_float()
    aux1 = row_float()
    cnt = int(0)
    old = nbr_count[i]
    for k in range(c.count):
        j = c.first + k
        if j == i:
            continue
        gap = wp.length(to_f32(min_image(particle_s[j] - si, h))) - ri - particle_radius[j]
        if gap < c.skin:
            if cnt >= ROW_CAPACITY:
                wp.atomic_max(world_fail, w, FAIL_ROW_OVERFLOW)
                break
            # a pair kept across the rebuild keeps its contact history
            sh = float(0.0)
            ax = wp.vec2(0.0, 0.0)
            for q in range(old):
                if nbr_index[i + q * N] == j:
                    sh = nbr_shear[i + q * N]
                    ax = nbr_aux[i + q * N]
            idx[cnt] = j
            shear[cnt] = sh
            aux0[cnt] = ax[0]
            aux1[cnt] = ax[1]
            cnt += 1
    for q in range(cnt):
        nbr_index[i + q * N] = idx[q]
        nbr_shear[i + q * N] = shear[q]
        nbr_aux[i + q * N] = wp.vec2(aux0[q], aux1[q])
    nbr_count[i] = cnt
    particle_s_ref[i] = si
    particle_r_ref[i] = ri
    if i == c.first:
        cell_h_ref[w] = h


def make_periodic_contacts(extensions: bool, pairs_once: bool = False):
    """The periodic cell's contact kernel, with or without the model extensions compiled in.

    ``pairs_once`` (the CPU): each pair is computed by its lower-index disc, which leaves the
    partner's share in the ``pair_*`` accumulators, as in the walled kernel
    (kernels.contact._make_eval_contacts): bit-identical, since rows are in index order and
    the CPU runs a launch's threads in index order.
    """
    pair_force = make_pair_force(extensions)

    @wp.kernel(module="unique", enable_backward=False)
    def eval_periodic_contacts(
        particle_world: wp.array(dtype=int),
        particle_s: wp.array(dtype=wp.vec2d),
        particle_u: wp.array(dtype=wp.vec2),
        particle_w: wp.array(dtype=float),
        particle_radius: wp.array(dtype=float),
        particle_radius0: wp.array(dtype=float),
        world_status: wp.array(dtype=int),
        model: wp.array(dtype=PeriodicLaw),
        control: wp.array(dtype=CellControl),
        cell_h: wp.array(dtype=wp.mat22d),
        nbr_count: wp.array(dtype=int),
        nbr_index: wp.array(dtype=int),
        # outputs
        nbr_shear: wp.array(dtype=float),
        nbr_aux: wp.array(dtype=wp.vec2),
        particle_f: wp.array(dtype=wp.vec2),
        particle_t: wp.array(dtype=float),
        particle_fsum: wp.array(dtype=float),
        particle_ncontact: wp.array(dtype=int),
        particle_stress: wp.array(dtype=wp.mat22),
        particle_overlap: wp.array(dtype=float),
        pair_f: wp.array(dtype=wp.vec2),
        pair_t: wp.array(dtype=float),
        pair_fsum: wp.array(dtype=float),
        pair_n: wp.array(dtype=int),
        pair_stress: wp.array(dtype=wp.mat22),
        pair_overlap: wp.array(dtype=float),
        world_fail: wp.array(dtype=int),
    ):
        i = wp.tid()
        w = particle_world[i]
        f = wp.vec2(0.0, 0.0)
        tq = float(0.0)
        fsum = float(0.0)
        nc = int(0)
        sig = wp.mat22(0.0, 0.0, 0.0, 0.0)
        omax = float(0.0)
        if wp.static(pairs_once):
            f, tq, fsum, nc = take_pair_shares(i, pair_f, pair_t, pair_fsum, pair_n)
            sig = pair_stress[i]
            omax = pair_overlap[i]
            pair_stress[i] = wp.mat22(0.0, 0.0, 0.0, 0.0)
            pair_overlap[i] = 0.0
        if world_status[w] != RUNNING:
            return
        m = model[w]
        c = control[w]
        h = cell_h[w]
        Lg = c.L
        L = wp.mat22(float(Lg[0, 0]), float(Lg[0, 1]), float(Lg[1, 0]), float(Lg[1, 1]))
        th = m.thickness
        expo = float(1.0)
        tau = float(0.0)
        mu_r = float(0.0)
        adh = float(0.0)
        if c.ext_on != 0:
            expo = m.exponent
            tau = m.relaxation_time * c.time_scale
            mu_r = m.rolling_friction
            adh = m.adhesion
        hist = tau > 0.0 or mu_r > 0.0
        N = particle_world.shape[0]
        for q in range(nbr_count[i]):
            slot = i + q * N
            j = nbr_index[slot]
            if wp.static(pairs_once):
                if j < i:
                    continue  # computed by j, whose share is already in the sums
            # canonical order a < b: both particles of a pair compute bit-identical values
            a = wp.min(i, j)
            b = wp.max(i, j)
            d = to_f32(min_image(particle_s[b] - particle_s[a], h))
            ra = particle_radius[a]
            rb = particle_radius[b]
            dist = wp.length(d)
            if dist <= 0.0:
                continue
            delta = ra + rb - dist
            if delta <= 0.0:
                nbr_shear[slot] = 0.0
                nbr_aux[slot] = wp.vec2(0.0, 0.0)
                continue
            n = d / dist
            t = perp(n)
            wa = particle_w[a]
            wb = particle_w[b]
            # b's image moves with the cell's affine field relative to a: + L d
            vrel = particle_u[b] - particle_u[a] + L * d - (wa * ra + wb * rb) * t
            ma = particle_mass(particle_radius0[a], m.density, th, m.mass_model)
            mb = particle_mass(particle_radius0[b], m.density, th, m.mass_model)
            mc = ma * mb / (ma + mb)
            fa, fs, mr = pair_force(
                m.law, m.modulus, th, m.contact_law, m.poisson, m.kn_ks, m.beta_n, m.beta_s, c.mu, c.dt,
                m.dashpot, expo, m.relax_ratio, tau, mu_r, adh, hist,
                ra, rb, mc, delta, n, t, vrel, wa, wb, slot, nbr_shear, nbr_aux,
            )  # fmt: skip
            tq += particle_radius[i] * fs
            if i == a:
                f += fa
                tq += mr
            else:
                f -= fa
                tq -= mr
            # half the pair's f_b ⊗ l on each of its particles (f_b = -fa, the force on b)
            sig += 0.5 * wp.outer(-fa, d)
            fsum += wp.length(fa)
            nc += 1
            omax = wp.max(omax, delta / wp.min(ra, rb))
            if wp.static(pairs_once):
                # the partner's share, in the order its own pass would add it (j = b)
                pair_f[j] = pair_f[j] - fa
                pair_t[j] = pair_t[j] + rb * fs - mr
                pair_stress[j] = pair_stress[j] + 0.5 * wp.outer(-fa, d)
                pair_fsum[j] = pair_fsum[j] + wp.length(fa)
                pair_n[j] = pair_n[j] + 1
                pair_overlap[j] = wp.max(pair_overlap[j], delta / wp.min(ra, rb))
        if omax > m.overlap_limit:
            wp.atomic_max(world_fail, w, FAIL_OVERLAP)
        particle_f[i] = f
        particle_t[i] = tq
        particle_fsum[i] = fsum
        particle_ncontact[i] = nc
        particle_stress[i] = sig
        particle_overlap[i] = omax

    return eval_periodic_contacts


@wp.kernel
def integrate_periodic(
    particle_world: wp.array(dtype=int),
    particle_radius0: wp.array(dtype=float),
    particle_f: wp.array(dtype=wp.vec2),
    particle_t: wp.array(dtype=float),
    world_status: wp.array(dtype=int),
    model: wp.array(dtype=PeriodicLaw),
    control: wp.array(dtype=CellControl),
    cfg: wp.array(dtype=PeriodicConfig),
    cell_h: wp.array(dtype=wp.mat22d),
    cell_h_ref: wp.array(dtype=wp.mat22d),
    particle_s_ref: wp.array(dtype=wp.vec2d),
    particle_r_ref: wp.array(dtype=float),
    # outputs
    particle_s: wp.array(dtype=wp.vec2d),
    particle_u: wp.array(dtype=wp.vec2),
    particle_w: wp.array(dtype=float),
    particle_radius: wp.array(dtype=float),
    world_rebuild_next: wp.array(dtype=int),
    world_fail: wp.array(dtype=int),
):
    # leapfrog on the fluctuating velocity with Cundall local damping (as YADE's
    # NewtonIntegrator in a periodic cell); the affine part of the motion is the cell's
    i = wp.tid()
    w = particle_world[i]
    if world_status[w] != RUNNING:
        return
    m = model[w]
    c = control[w]
    dt = c.dt
    r0 = particle_radius0[i]
    mass = particle_mass(r0, m.density, m.thickness, m.mass_model)
    inertia = particle_inertia(mass, r0, m.mass_model)
    f = particle_f[i]
    u = particle_u[i]
    u = u + wp.vec2(local_damping(f[0], u[0], c.alpha), local_damping(f[1], u[1], c.alpha)) * (dt / mass)
    om = float(0.0)
    if m.rotation != 0:
        om = particle_w[i] + local_damping(particle_t[i], particle_w[i], c.alpha) * (dt / inertia)
    if not (wp.isfinite(u[0]) and wp.isfinite(u[1]) and wp.isfinite(om)):
        wp.atomic_max(world_fail, w, FAIL_NAN)
        return
    h = cell_h[w]
    s = particle_s[i] + wp.inverse(h) * wp.vec2d(wp.float64(u[0] * dt), wp.float64(u[1] * dt))
    s = wp.vec2d(s[0] - wp.floor(s[0]), s[1] - wp.floor(s[1]))
    r = r0 * c.radius_scale
    particle_s[i] = s
    particle_u[i] = u
    particle_w[i] = om
    particle_radius[i] = r
    # rebuild once the non-affine displacement since the rows were built, plus growth, uses
    # a quarter of the skin (both particles of a pair: half; the cell's strain has the other half)
    moved = to_f32(min_image(s - particle_s_ref[i], cell_h_ref[w]))
    if wp.length(moved) + (r - particle_r_ref[i]) > 0.25 * cfg[w].skin:
        world_rebuild_next[w] = 1


@wp.func
def servo_rate(sigma: float, target: float, stiffness: float, time_constant: float, rate_max: float):
    """Strain rate [1/s] of a cell axis that closes the stress error over ``time_constant`` [s].

    The cell's affine response is immediate, σ ≈ K ε + K τ_v ε̇ (K ≤ ~k_n/t the affine
    stiffness, τ_v = η/k_n the dashpots' time), so the rate ε̇ = (σ - σ*)/(K T) converges
    without overshoot for T > τ_v and T > dt (PeriIsoCompressor's rule, with the dashpot's
    feedthrough); positive (expansion) where the stress exceeds the target.
    """
    return wp.clamp((sigma - target) / (stiffness * time_constant), -rate_max, rate_max)


@wp.kernel
def update_periodic_worlds(
    cfg: wp.array(dtype=PeriodicConfig),
    model: wp.array(dtype=PeriodicLaw),
    particle_f: wp.array(dtype=wp.vec2),
    particle_fsum: wp.array(dtype=float),
    particle_ncontact: wp.array(dtype=int),
    particle_stress: wp.array(dtype=wp.mat22),
    particle_overlap: wp.array(dtype=float),
    particle_radius: wp.array(dtype=float),
    world_fail: wp.array(dtype=int),
    # outputs
    world_status: wp.array(dtype=int),
    world_rebuild: wp.array(dtype=int),
    world_rebuild_next: wp.array(dtype=int),
    control: wp.array(dtype=CellControl),
    progress: wp.array(dtype=PeriodicProgress),
    cell_h: wp.array(dtype=wp.mat22d),
    cell_h_ref: wp.array(dtype=wp.mat22d),
    world_stress: wp.array(dtype=wp.mat22),
    curve: wp.array(dtype=CurveSample),
):
    w = wp.tid()
    world_rebuild[w] = world_rebuild_next[w]
    world_rebuild_next[w] = 0
    if world_status[w] != RUNNING:
        return
    if world_fail[w] != 0:
        world_status[w] = 2
        return
    c = cfg[w]
    m = model[w]
    ctl = control[w]
    pr = progress[w]
    h = cell_h[w]
    area = h[0, 0] * h[1, 1]
    # σ = (1/(A t)) Σ f ⊗ l, summed in float64 in the world's particle order
    s64 = wp.mat22d(wp.float64(0.0), wp.float64(0.0), wp.float64(0.0), wp.float64(0.0))
    fres = float(0.0)
    fcon = float(0.0)
    ncon = int(0)
    omax = float(0.0)
    solid = float(0.0)
    for k in range(c.count):
        i = c.first + k
        ps = particle_stress[i]
        s64 += wp.mat22d(wp.float64(ps[0, 0]), wp.float64(ps[0, 1]), wp.float64(ps[1, 0]), wp.float64(ps[1, 1]))
        fres += wp.length(particle_f[i])
        fcon += particle_fsum[i]
        ncon += particle_ncontact[i]
        omax = wp.max(omax, particle_overlap[i])
        r = particle_radius[i]
        solid += wp.pi * r * r
    s64 = s64 / (area * wp.float64(m.thickness))
    sig = wp.mat22(float(s64[0, 0]), float(s64[0, 1]), float(s64[1, 0]), float(s64[1, 1]))
    world_stress[w] = sig
    # unbalanced force: mean resultant over mean contact force (YADE's unbalancedForce)
    unb = float(1.0)
    if fcon > 0.0:
        unb = (fres / float(c.count)) / (fcon / float(ncon))
    pr.unbalanced = unb
    ps_ = pr.phase_step + 1
    pr.phase_step = ps_
    dt = ctl.dt
    p0 = c.confining
    zero = wp.float64(0.0)
    Lxx = zero
    Lyy = zero
    Lxy = zero
    if pr.phase == GROW:
        ctl.radius_scale = c.s0 + (1.0 - c.s0) * wp.min(1.0, float(ps_) / float(c.grow_steps))
        if ps_ >= c.grow_steps:
            ctl.radius_scale = 1.0
            pr.phase = ISO
            pr.phase_step = 0
    elif pr.phase == ISO or pr.phase == BALANCE:
        # isotropic servo of the cell to σ = p0·I (YADE's PeriIsoCompressor for the axes; the
        # tilt takes the shear stress a random fabric carries to zero, so a shear test starts at τ = 0)
        tau_xy = 0.5 * (sig[0, 1] + sig[1, 0])
        Lxx = wp.float64(servo_rate(sig[0, 0], p0, c.stiffness, c.servo_time, c.servo_rate))
        Lyy = wp.float64(servo_rate(sig[1, 1], p0, c.stiffness, c.servo_time, c.servo_rate))
        Lxy = wp.float64(servo_rate(tau_xy, 0.0, c.stiffness, c.servo_time, c.servo_rate))
        err = wp.max(wp.max(wp.abs(sig[0, 0] / p0 - 1.0), wp.abs(sig[1, 1] / p0 - 1.0)), wp.abs(tau_xy / p0))
        pr.stress_error = err
        done = err < c.tolerance and unb < c.unbalanced and ps_ >= c.min_phase_steps
        if done or ps_ >= c.max_phase_steps:
            pr.phase_step = 0
            if pr.phase == ISO:
                # packing made, frictionless: the test's contact law from here, re-balanced
                if c.genesis_only != 0:
                    world_status[w] = 1
                pr.phase = BALANCE
                ctl.mu = m.friction
                ctl.alpha = m.local_damping
                ctl.dt = c.dt_test
                ctl.ext_on = 1
            else:
                pr.phase = LOAD
                pr.h0 = h
                pr.porosity = 1.0 - solid / float(area)
                pr.coordination = float(ncon) / float(c.count)
                pr.time = 0.0
                Lxx = zero
                Lyy = zero
                Lxy = zero
    else:
        h0 = pr.h0
        ly0 = h0[1, 1]
        strain = float((ly0 - h[1, 1]) / ly0)
        rate = wp.float64(c.strain_rate) * ly0 / h[1, 1]
        if c.loading == LOAD_SHEAR:
            strain = float((h[0, 1] - h0[0, 1]) / ly0)
            Lxy = rate
            Lyy = wp.float64(servo_rate(sig[1, 1], p0, c.stiffness, c.servo_time, c.servo_rate))
        else:
            Lyy = -rate
            if c.loading == LOAD_BIAXIAL:
                Lxx = wp.float64(servo_rate(sig[0, 0], p0, c.stiffness, c.servo_time, c.servo_rate))
        pr.overlap_max = wp.max(pr.overlap_max, omax)
        k = pr.sample
        if k < c.samples and strain >= float(k) * c.d_strain:
            a0 = h0[0, 0] * h0[1, 1]
            curve[w * c.samples + k] = CurveSample(
                strain, sig[0, 0], sig[1, 1], sig[0, 1], sig[1, 0], float(wp.float64(1.0) - area / a0), pr.time
            )
            k += 1
            pr.sample = k
        if strain >= c.max_strain or k >= c.samples:
            world_status[w] = 1
    # the cell moves on: ḣ = L h (float64)
    Lm = wp.mat22d(Lxx, Lxy, zero, Lyy)
    ctl.L = Lm
    h = h + (Lm * h) * wp.float64(dt)
    cell_h[w] = h
    pr.time = pr.time + dt
    pr.step = pr.step + 1
    if pr.step >= c.max_steps and world_status[w] == RUNNING:
        world_fail[w] = FAIL_STEP_LIMIT
        world_status[w] = 2
    # the cell's strain since the rows were built stretches a pair's distance by at most
    # ||F - I||·|l|: past half the skin, rebuild
    F = h * wp.inverse(cell_h_ref[w])
    e00 = float(F[0, 0]) - 1.0
    e01 = float(F[0, 1])
    e11 = float(F[1, 1]) - 1.0
    if wp.sqrt(e00 * e00 + e01 * e01 + e11 * e11) * (c.reach + 1.5 * c.skin) > 0.5 * c.skin:
        world_rebuild[w] = 1
    if world_rebuild[w] != 0:
        pr.rebuilds = pr.rebuilds + 1
    control[w] = ctl
    progress[w] = pr
