"""Batched worlds: host-side description (:class:`WorldSpec`) and device arrays (:class:`Batch`).

Flat particle arrays carry a ``particle_world`` index; per-world arrays of shape
``[world_count]`` hold every swept parameter. Each world keeps its own time step,
cell grid and walls. Nothing here depends on which worlds share the batch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .bonds import BondArrays, Bonds
from .params import Cohesion, Material

__all__ = ["WorldSpec", "Batch", "Model", "State", "Control", "critical_timestep", "FAIL_REASONS"]

NO_STEP_LIMIT = 2**31 - 1
FAIL_REASONS = {
    1: "non-finite position or velocity (numerical blow-up; lower timestep_factor)",
    2: "runaway overlap (overlap above the limit: contacts too soft for the load, or time step unstable; the linear law's limit is half a radius: for large compression use contact_law=tatara)",
    3: "particle escaped the domain",
    4: "neighbour row overflow (too many neighbours within the interaction range)",
    5: "cell overflow (particles far too densely packed)",
    6: "step limit reached before the scenario finished",
    7: "bond row overflow (a grain within bond_gap of more grains than it can hold bonds: lower bond_gap)",
}
# a tatara world past its own limit: the advice to switch laws would be no help there
TATARA_OVERLAP_REASON = "runaway overlap (above the tatara law's limit: a pair past 1.4 radii or a wall contact past 0.7, 70 % compression of a grain, beyond the law's ~50 % range; or time step unstable)"


def _damped_limit(omega: float, zeta: float) -> float:
    """Leapfrog stability limit [s] of a mode of frequency ω [rad/s] and damping ratio ζ [-].

    With the dashpot on the lagged velocity v_(n-1/2), the step's characteristic
    polynomial λ² - (2 - 2ζh - h²)λ + (1 - 2ζh), h = ω·dt, has a root at -1 when
    h = 2(sqrt(1+ζ²) - ζ): the undamped 2/ω, cut to 0.41 of it at ζ = 1.
    """
    return 2.0 / omega * (math.sqrt(1.0 + zeta * zeta) - zeta)


def peak_normal_stiffness(mat: Material, r_min: float, r_max: float) -> float:
    """Largest normal contact stiffness [N/m] of grains with radii in [r_min, r_max] (before
    ``stiffness_peak_factor``): the stiffness law's largest k_n, or the tatara law's tangent
    at the largest overlap a world can reach before it fails."""
    from .contact import LAW_CODES

    if LAW_CODES[mat.stiffness_law] == 1:
        kn = 2.0 * mat.modulus * 2.0 * r_max
    elif LAW_CODES[mat.stiffness_law] == 2:
        kn = mat.modulus * r_max  # 2E R_a R_b/(R_a+R_b) grows with both radii
    else:
        kn = mat.modulus * mat.thickness  # 2 min(R_a,R_b) t/(R_a+R_b) peaks at equal radii
    if mat.contact_law == "tatara":
        from .large_strain import TATARA_STEP_OVERLAP, tatara_peak_stiffness

        kn = tatara_peak_stiffness(mat.modulus, mat.poisson_ratio, mat.thickness, r_min, r_max, TATARA_STEP_OVERLAP)
    return kn


def smallest_mass_and_spin(mat: Material, r_min: float) -> tuple[float, float]:
    """(mass of the smallest grain [kg], m R²/I of a grain [-], 0 without rotation)."""
    if mat.mass_model == "sphere":
        m_min = mat.density * 4.0 / 3.0 * math.pi * r_min**3
    else:
        m_min = mat.density * math.pi * r_min**2 * mat.thickness
    return m_min, (2.0 if mat.mass_model == "disc" else 2.5) if mat.rotation else 0.0


def critical_timestep(mat: Material, r_min: float, r_max: float, frictionless: bool = False) -> float:
    """Explicit stability limit [s] of the stiffest contact a particle can have.

    The smaller of two pair modes, each bounded by the smallest mass m_min and the
    largest stiffness:

    - normal: k_n on the reduced mass, 1/m = 2/m_min, damping ratio β_n;
    - shear: k_s on the contact point's tangential mass 1/m_t = (1 + m R²/I)·2/m_min
      (both translations and both spins; 6/m_min for discs), whose dashpot (η on the
      reduced mass m_c) gives ζ = β_s sqrt(m_c/m_t) = β_s sqrt(1 + m R²/I).

    With rolling resistance, its undamped rolling spring on a wall is a third mode. Under the
    `seed` van der Waals law the ramp below z0 is a spring of A R_eq/(6 z0³) on the gap, with
    no dashpot (the pair does not touch): an undamped pair mode at R_eq = r_max/2 (1.3e4 N/m
    at r = 0.2 mm, A = 1e-19 J, z0 = 0.5 nm, 1.7e3 N/m at 1 nm, against Table 1's
    k_n = 3.9e3 N/m). Each is :func:`_damped_limit`. The safety factor
    (``timestep_factor``) covers a particle's several contacts, which add their stiffnesses.
    ``frictionless`` (genesis, dry and with μ = 0, so no shear force and no cohesion) keeps
    the normal mode only.
    """
    kn = peak_normal_stiffness(mat, r_min, r_max)
    ks = kn / mat.stiffness_ratio
    m_min, spin = smallest_mass_and_spin(mat, r_min)
    normal = _damped_limit(math.sqrt(kn * mat.stiffness_peak_factor * 2.0 / m_min), mat.beta_n)
    shear = _damped_limit(math.sqrt(ks * (1.0 + spin) * 2.0 / m_min), mat.beta_s * math.sqrt(1.0 + spin))
    if frictionless:
        return normal
    limits = [normal, shear]
    if mat.vdw_ramp > 0:
        limits.append(_damped_limit(math.sqrt(mat.vdw_ramp * 0.5 * r_max * 2.0 / m_min), 0.0))
    if mat.rolling_friction > 0 and spin > 0:
        # rolling spring k_r = 2.25 k_n μ_r² R_r², undamped; stiffest on a flat wall (R_r = R)
        # against one spin: ω² = k_r/I = 2.25 μ_r² k_n (m R²/I)/m
        limits.append(
            _damped_limit(
                math.sqrt(2.25 * mat.rolling_friction**2 * kn * mat.stiffness_peak_factor * spin / m_min), 0.0
            )
        )
    return min(limits)


def bonded_timestep(mat, bonds: Bonds, r_min: float, r_max: float) -> float:
    """Stability limit [s] with the bonds in parallel with the contacts.

    A bond adds its stiffness to its contact's: normal k_n + k̄_n A, shear k_s + k̄_s A, where
    k̄_n A = Ē 2λ̄ min(R_a,R_b) t/(R_a+R_b) is largest, Ē λ̄ t, for equal grains. Each mode is the
    contact's (model.critical_timestep) with that stiffness added, its damping ratio scaled by
    sqrt(k/(k + k̄A)) (the dashpot stays the contact's). A third, the bending spring k̄_n I on
    the relative spin of two discs, ω² = k̄_n I (1/I_a + 1/I_b), is largest for the smallest
    equal pair: 4Ē λ̄³ t/(3 m_min) (disc, I = m r²/2). The result is at most the contact's limit.
    """
    kn0 = peak_normal_stiffness(mat, r_min, r_max)
    kn = kn0 * mat.stiffness_peak_factor
    ks = kn0 / mat.stiffness_ratio  # as critical_timestep's shear mode
    kbn = bonds.modulus * bonds.radius_factor * mat.thickness
    kbs = kbn / bonds.stiffness_ratio
    m_min, spin = smallest_mass_and_spin(mat, r_min)
    limits = [
        critical_timestep(mat, r_min, r_max),
        _damped_limit(math.sqrt((kn + kbn) * 2.0 / m_min), mat.beta_n * math.sqrt(kn / (kn + kbn))),
        _damped_limit(
            math.sqrt((ks + kbs) * (1.0 + spin) * 2.0 / m_min),
            mat.beta_s * math.sqrt(1.0 + spin) * math.sqrt(ks / (ks + kbs)),
        ),
    ]
    if mat.rotation:
        # k̄_n I = Ē/(2r) (2/3)(λ̄r)³ t on 2/I_min = 2 spin/(m r²): ω² = (2/3) Ē λ̄³ t spin/m_min
        limits.append(
            _damped_limit(
                math.sqrt(2.0 / 3.0 * bonds.modulus * bonds.radius_factor**3 * mat.thickness * spin / m_min), 0.0
            )
        )
    return min(limits)


@dataclass
class WorldSpec:
    """One world: particles, walls, material and numerical settings (SI units)."""

    material: Material
    x: np.ndarray
    """Particle centres [m], shape (n, 2)."""
    radius: np.ndarray
    """Particle radii [m], shape (n,)."""
    lo: tuple[float, float]
    """Lower corner of the domain [m]; a particle leaving it has escaped."""
    hi: tuple[float, float]
    """Upper corner of the domain [m]."""
    dt: float
    """Time step [s]."""
    walls: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    """Wall segments (x0, y0, x1, y1) [m], shape (m, 4)."""
    wall_v: np.ndarray | None = None
    """Wall velocities [m/s], shape (m, 2)."""
    v: np.ndarray | None = None
    """Initial particle velocities [m/s], shape (n, 2)."""
    w: np.ndarray | None = None
    """Initial spins [rad/s], shape (n,)."""
    skin: float | None = None
    """Verlet skin [m]; default 0.2·min radius."""
    interaction_range: float = 0.0
    """Extra gap [m] within which non-contact forces act (cohesion)."""
    overlap_limit: float | None = None
    """Overlap, as a fraction of the smaller radius, above which the world fails [-];
    None: the contact law's (``Material.overlap_limit``: 0.5 linear, 1.4 tatara)."""
    escape_remove: bool = False
    """Remove particles that leave the domain instead of failing the world."""
    max_steps: int | None = None
    """Step limit [-]: the world fails with "step limit reached" after this many of its own
    steps (None: none), whatever the length of the batch's run, so a case ends alike alone
    and in a batch of longer cases."""
    radius_scale: float = 1.0
    """Initial radius scale (genesis grows radii from this to 1) [-]."""
    max_growth: float = 1.0
    """Largest floater growth factor the scenario may apply [-]."""
    cohesion: Cohesion | None = None
    """Capillary bridges and van der Waals attraction (None: dry, cohesionless)."""
    bonds: Bonds | None = None
    """Parallel bonds (engine/bonds.py; None: none). They form when the scenario asks, or at
    the first step with ``bond_at_start``."""
    bond_at_start: bool = False
    """Form the bonds at the first step, from the initial positions [-] (tests)."""

    def reach(self) -> float:
        """Gap [m] within which forces act: the larger of ``interaction_range`` and cohesion's
        (and the gap within which bonds form: the neighbour rows they form from must hold it)."""
        coh = self.cohesion.interaction_range(float(self.radius.max()) * self.max_growth) if self.cohesion else 0.0
        if self.bonds is not None:
            coh = max(coh, self.bonds.gap)
        return max(self.interaction_range, coh)

    @property
    def n(self) -> int:
        return len(self.radius)


def _cat(parts, dtype, shape_tail=()):
    if not parts:
        return np.zeros((0,) + shape_tail, dtype=dtype)
    return np.concatenate([np.asarray(p, dtype=dtype).reshape((-1,) + shape_tail) for p in parts])


class Model:
    """What does not change during a run, per world and per particle: sizes, host copies of
    the layout (``np_*``), each world's material and cohesion parameters, domain, cell grid,
    overlap and step limits (``world_*``), each particle's world and full radius. Written
    once, by :class:`Batch`."""


class State:
    """What a step advances: particle kinematics and radii (``particle_*``), the force each
    gathered, contact history (neighbour rows ``nbr_*``, their rebuild buffers ``tmp_*``, wall
    slots ``pw_*``), cell lists, each world's clock, status and failure code (``world_*``), and
    the force on each wall (``wall_f``). Written by the solver's kernels; a scenario's update
    kernel also ends a world (``world_status``) and removes particles (``particle_active``).

    Updated in place: the integrator reads and writes each particle's position, velocity and
    spin in that particle's thread, and the contact kernel only reads them, so an in/out pair
    would add a copy of each array a step and remove none. The neighbour rows are
    double-buffered (``tmp_*``) where a rebuild needs the old rows."""


class Control:
    """What a scenario drives between and inside steps: the walls (anchors, velocities, start
    times, activity, own friction; ``wall_p0``/``wall_p1`` follow from them at each step), each
    particle's floater growth factor (``particle_growth``, genesis), and the per-world values
    a phase changes: friction, damping and gravity (``*_now``), the time
    step (genesis runs at the frictionless limit, the test at the full one: ``world_dt``),
    cohesion on or off (``world_capillary``, ``world_vdw``: off while a specimen grows), the
    radius scale of a growing specimen, whether the model extensions act (``world_ext_on``)
    and the quasi-static time scale (``world_time_scale``). The material's own values stay in
    the Model (``world_mu``, ``world_gravity``, ...): a phase's ``*_now`` starts from them."""


class Batch:
    """Device arrays for a list of worlds: ``model``, ``state`` and ``control``, in the manner
    of Newton's Model/State/Control; ``bonds`` (engine/bonds.py, None without bonds) keeps its
    own parameters and state together. ``device``, ``worlds``, ``world_count`` and
    ``particle_count`` describe the batch."""

    def __init__(self, worlds: list[WorldSpec], device: str = "cpu", row_capacity: int = 16):
        import warp as wp

        from .contact import DASHPOT_CODES, LAW_CODES, MASS_CODES, VDW_LAW_CODES
        from .kernels.neighbors import ROW_MAX
        from .large_strain import CONTACT_LAW_CODES

        if not 1 <= row_capacity <= int(ROW_MAX):
            raise ValueError(
                f"row_capacity: must be 1-{int(ROW_MAX)} partners (the neighbour kernel's local row); got {row_capacity}"
            )
        self.model = m = Model()
        self.state = st = State()
        self.control = c = Control()
        self.device = m.device = device
        self.worlds = worlds
        self.world_count = m.world_count = W = len(worlds)
        m.row_capacity = row_capacity
        counts = np.array([s.n for s in worlds], dtype=np.int32)
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int32)
        self.particle_count = m.particle_count = N = int(counts.sum())
        wcounts = np.array([len(s.walls) for s in worlds], dtype=np.int32)
        wstarts = np.concatenate([[0], np.cumsum(wcounts)[:-1]]).astype(np.int32)
        m.np_world_particle_start = starts
        m.np_world_particle_count = counts
        m.np_world_wall_start = wstarts
        m.np_world_wall_count = wcounts

        # cell grids, one per world
        lo, gn, csize, cstart, skins = [], [], [], [], []
        total_cells = 0
        cap = 8
        for s in worlds:
            rmin, rmax = float(s.radius.min()), float(s.radius.max())
            skin = s.skin if s.skin is not None else 0.2 * rmin
            skins.append(skin)
            size = 2.0 * rmax * s.max_growth + skin + s.reach()
            nx = max(1, int(math.ceil((s.hi[0] - s.lo[0]) / size)))
            ny = max(1, int(math.ceil((s.hi[1] - s.lo[1]) / size)))
            lo.append(s.lo)
            gn.append((nx, ny))
            csize.append(size)
            cstart.append(total_cells)
            total_cells += nx * ny
            rsmall = rmin * min(1.0, s.radius_scale)
            cap = max(cap, int(math.ceil(1.2 * size * size / (math.pi * rsmall * rsmall))) + 2)
        m.cell_capacity = cap

        def arr(a, dtype):
            return wp.array(a, dtype=dtype, device=device)

        f32, i32 = np.float32, np.int32
        mats = [s.material for s in worlds]
        m.particle_world = arr(np.repeat(np.arange(W, dtype=i32), counts), int)
        m.particle_radius0 = arr(_cat([s.radius for s in worlds], f32), float)
        st.particle_radius = arr(_cat([s.radius * s.radius_scale for s in worlds], f32), float)
        c.particle_growth = arr(np.ones(N, f32), float)
        st.particle_active = arr(np.ones(N, i32), int)
        st.particle_x = arr(_cat([s.x for s in worlds], f32, (2,)), wp.vec2)
        # what float32 rounding took from particle_x [m], given back at the next step (Kahan)
        st.particle_x_lo = wp.zeros(N, dtype=wp.vec2, device=device)
        st.particle_v = arr(_cat([s.v if s.v is not None else np.zeros((s.n, 2)) for s in worlds], f32, (2,)), wp.vec2)
        st.particle_w = arr(_cat([s.w if s.w is not None else np.zeros(s.n) for s in worlds], f32), float)
        st.particle_f = wp.zeros(N, dtype=wp.vec2, device=device)
        st.particle_t = wp.zeros(N, dtype=float, device=device)
        st.particle_fsum = wp.zeros(N, dtype=float, device=device)
        st.particle_ncontact = wp.zeros(N, dtype=int, device=device)
        # a partner's share of the pairs computed by lower-index particles (the CPU's contact
        # kernel, kernels.contact.contact_kernel); zero between launches
        st.pair_f = wp.zeros(N, dtype=wp.vec2, device=device)
        st.pair_t = wp.zeros(N, dtype=float, device=device)
        st.pair_n = wp.zeros(N, dtype=int, device=device)
        st.pair_fsum = wp.zeros(N, dtype=float, device=device)
        st.particle_x_ref = wp.zeros(N, dtype=wp.vec2, device=device)
        st.particle_r_ref = wp.zeros(N, dtype=float, device=device)

        K = row_capacity
        # neighbour rows and wall slots are slot-major (slot s of particle i at s·N + i)
        st.nbr_count = wp.zeros(N, dtype=int, device=device)
        st.nbr_index = wp.zeros(N * K, dtype=int, device=device)
        st.nbr_shear = wp.zeros(N * K, dtype=float, device=device)
        st.nbr_state = wp.zeros(N * K, dtype=int, device=device)
        st.tmp_count = wp.zeros(N, dtype=int, device=device)
        st.tmp_index = wp.zeros(N * K, dtype=int, device=device)
        st.tmp_shear = wp.zeros(N * K, dtype=float, device=device)
        st.tmp_state = wp.zeros(N * K, dtype=int, device=device)
        st.pw_id = arr(np.full(N * 4, -1, i32), int)
        st.pw_shear = wp.zeros(N * 4, dtype=float, device=device)
        st.pw_state = wp.zeros(N * 4, dtype=int, device=device)
        # extension history per contact: (rolling moment on the lower index [N m], Maxwell arm force [N])
        st.nbr_aux = wp.zeros(N * K, dtype=wp.vec2, device=device)
        st.tmp_aux = wp.zeros(N * K, dtype=wp.vec2, device=device)
        st.pw_aux = wp.zeros(N * 4, dtype=wp.vec2, device=device)
        st.particle_nbridge = wp.zeros(N, dtype=int, device=device)
        st.particle_nbridge_next = wp.zeros(N, dtype=int, device=device)

        st.cell_count = wp.zeros(total_cells, dtype=int, device=device)
        st.cell_items = wp.zeros(total_cells * cap, dtype=int, device=device)

        walls = _cat([s.walls for s in worlds], f32, (4,))
        m.wall_count = len(walls)
        wv = _cat([s.wall_v if s.wall_v is not None else np.zeros((len(s.walls), 2)) for s in worlds], f32, (2,))
        m.np_walls = walls
        c.wall_p0 = arr(walls[:, 0:2], wp.vec2)
        c.wall_p1 = arr(walls[:, 2:4], wp.vec2)
        c.wall_anchor0 = arr(walls[:, 0:2], wp.vec2)
        c.wall_anchor1 = arr(walls[:, 2:4], wp.vec2)
        c.wall_t0 = wp.zeros(len(walls), dtype=wp.float64, device=device)
        c.wall_v = arr(wv, wp.vec2)
        c.wall_active = arr(np.ones(len(walls), i32), int)
        c.wall_mu = arr(np.full(len(walls), -1.0, f32), float)  # per-wall friction; < 0: the world's wall friction
        st.wall_f = wp.zeros(len(walls), dtype=wp.vec2, device=device)

        def per_world(values, dtype):
            return arr(np.asarray(values, dtype=f32 if dtype is float else i32), dtype)

        m.world_particle_start = per_world(starts, int)
        m.world_particle_count = per_world(counts, int)
        m.world_wall_start = per_world(wstarts, int)
        m.world_wall_count = per_world(wcounts, int)
        m.world_law = per_world([LAW_CODES[mat.stiffness_law] for mat in mats], int)
        m.world_modulus = per_world([mat.modulus for mat in mats], float)
        m.world_kn_ks = per_world([mat.stiffness_ratio for mat in mats], float)
        m.world_beta_n = per_world([mat.beta_n for mat in mats], float)
        m.world_beta_s = per_world([mat.beta_s for mat in mats], float)
        m.world_mu = per_world([mat.friction for mat in mats], float)
        m.world_mu_wall = per_world([mat.wall_friction for mat in mats], float)
        m.world_alpha = per_world([mat.local_damping for mat in mats], float)
        m.world_gravity = per_world([mat.gravity for mat in mats], float)
        c.world_mu_now = per_world([mat.friction for mat in mats], float)
        c.world_mu_wall_now = per_world([mat.wall_friction for mat in mats], float)
        c.world_alpha_now = per_world([mat.local_damping for mat in mats], float)
        c.world_gravity_now = per_world([mat.gravity for mat in mats], float)
        m.world_density = per_world([mat.density for mat in mats], float)
        m.world_thickness = per_world([mat.thickness for mat in mats], float)
        m.world_mass_model = per_world([MASS_CODES[mat.mass_model] for mat in mats], int)
        m.world_dashpot = per_world([DASHPOT_CODES[mat.dashpot] for mat in mats], int)
        m.world_rotation = per_world([1 if mat.rotation else 0 for mat in mats], int)
        m.world_exponent = per_world([mat.stiffness_exponent for mat in mats], float)
        m.world_tau = per_world([mat.relaxation_time for mat in mats], float)
        m.world_relax_ratio = per_world([mat.relaxing_ratio for mat in mats], float)
        m.world_mu_roll = per_world([mat.rolling_friction for mat in mats], float)
        m.world_adhesion = per_world([mat.adhesion for mat in mats], float)
        # scenarios may hold the extensions off while a specimen is made (0) and set the
        # factor by which a quasi-static speed-up shortens physical relaxation times
        c.world_ext_on = per_world(np.ones(W), int)
        c.world_time_scale = per_world(np.ones(W), float)
        m.any_extension = any(
            mat.rolling_friction > 0 or mat.relaxation_time > 0 or mat.stiffness_exponent != 1.0 or mat.adhesion > 0
            for mat in mats
        ) or any(
            mat.contact_law != "linear" for mat in mats
        )  # the tatara law is compiled into the extended kernel only
        c.world_dt = per_world([s.dt for s in worlds], float)
        m.world_overlap_limit = per_world(
            [s.material.overlap_limit if s.overlap_limit is None else s.overlap_limit for s in worlds], float
        )
        m.world_contact_law = per_world([CONTACT_LAW_CODES[mat.contact_law] for mat in mats], int)
        m.world_poisson = per_world([mat.poisson_ratio for mat in mats], float)
        m.world_skin = per_world(skins, float)
        m.world_range = per_world([s.reach() for s in worlds], float)
        coh = [s.cohesion or Cohesion() for s in worlds]
        m.any_capillary = any(co.capillary for co in coh)
        m.any_cohesion = any(co.capillary or co.vdw for co in coh)
        c.world_capillary = per_world([int(co.capillary) for co in coh], int)
        m.world_water_content = per_world([co.water_content for co in coh], float)
        m.world_gamma = per_world([co.surface_tension for co in coh], float)
        m.world_theta = per_world([co.contact_angle for co in coh], float)
        c.world_vdw = per_world([int(co.vdw) for co in coh], int)
        m.world_hamaker = per_world([co.hamaker for co in coh], float)
        m.world_z0 = per_world([co.z0 for co in coh], float)
        m.world_vdw_law = per_world([VDW_LAW_CODES[co.vdw_law] for co in coh], int)
        m.world_wall_cohesion = per_world([int(co.walls) for co in coh], int)
        c.world_radius_scale = per_world([s.radius_scale for s in worlds], float)
        m.world_escape_remove = per_world([1 if s.escape_remove else 0 for s in worlds], int)
        m.world_max_steps = per_world(
            [NO_STEP_LIMIT if s.max_steps is None else min(int(s.max_steps), NO_STEP_LIMIT) for s in worlds], int
        )
        m.world_lo = arr(np.array([s.lo for s in worlds], f32), wp.vec2)
        m.world_hi = arr(np.array([s.hi for s in worlds], f32), wp.vec2)
        m.world_grid_lo = arr(np.array(lo, f32), wp.vec2)
        m.world_grid_n = arr(np.array(gn, i32), wp.vec2i)
        m.world_cell_size = per_world(csize, float)
        m.world_cell_start = per_world(cstart, int)

        # parallel bonds: arrays only where a world has them (the solver launches their kernels then)
        self.bonds = BondArrays(worlds, N, device) if any(s.bonds is not None for s in worlds) else None

        st.world_status = wp.zeros(W, dtype=int, device=device)
        st.world_fail = wp.zeros(W, dtype=int, device=device)
        st.world_rebuild = arr(np.ones(W, i32), int)  # every world builds its rows at the first step
        st.world_rebuild_next = wp.zeros(
            W, dtype=int, device=device
        )  # raised by the integrator, handed over at the step's end
        st.world_time = wp.zeros(W, dtype=wp.float64, device=device)
        st.world_step = wp.zeros(W, dtype=int, device=device)
