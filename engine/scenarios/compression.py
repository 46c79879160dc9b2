"""Scenario ``compression``: uniaxial compression of a 2D hydrogel specimen (SPEC §5-6).

Genesis (grow radii without friction or gravity, relax, settle under gravity, treat
floaters), then the top platen moves down at ``platen_speed``; the stress
σ = F_top/(L t) is sampled at fixed strain increments ε = Δh/H0. Every phase runs on
the device, per world, so worlds of one batch may be in different phases.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from ..bonds import bond_params, bonds_from
from ..genesis import (
    check_fill,
    implied_particles,
    jittered_positions,
    parse_packing,
    particle_count,
    random_radii,
    read_packing,
)
from ..kernels.genesis import GenesisConfig, genesis_config, genesis_phase, start_test_law, unbalanced_force_ratio
from ..kernels.sampling import track_largest_overlap
from ..kernels.views import MaterialArrays, ParticleArrays, PhaseArrays, WallArrays, scenario_views
from ..model import WorldSpec, bonded_timestep
from ..params import Param, cohesion_from, cohesion_params, material_from, material_params
from ..solver import restart_wall_at_height
from ..structs import global_walls, struct_array
from .base import Case, Scenario, require
from .common import run_batch, run_sampled_batch, time_steps

wp.set_module_options({"enable_backward": False})  # no gradients are taken: skip compiling the adjoint kernels

GROW, SETTLE, FLOAT, LOAD = 0, 1, 2, 3
WALLS = ("bottom_wall", "left_wall", "right_wall", "top_wall")  # the CompressionConfig fields that index walls
LOAD_PHASE = wp.constant(LOAD)
OVERLAP_EVERY = 20  # steps between checks of the largest overlap (max_overlap)
GENESIS_DAMPING = 0.7  # strong local damping while the specimen is made: only its end state matters
FLOATER_GROWTH_STEP = 1.01  # radius factor per floater round (PFC-style radius expansion)
MAX_GROWTH = 1.05  # a floater grows at most 5 %, so the size distribution stays as asked

PARAMS = (
    material_params()
    + cohesion_params()
    + bond_params()
    + (
        Param("radius", 0.2e-3, "m", "mean particle radius", float, low=0.0, low_open=True),
        Param("radius_spread", 0.2, "-", "radii uniform in [r(1-s), r(1+s)]", float, low=0.0, high=0.9),
        Param(
            "porosity",
            0.35,
            "-",
            "target porosity for the particle count N = 4A(1-n)/(π<d²>) (seed §3.2)",
            float,
            low=0.05,
            high=0.9,
        ),
        Param("particles", 0, "-", "number of particles; 0 = from the target porosity", int, low=0, high=200000),
        Param("width", 20e-3, "m", "specimen width L (box)", float, low=0.0, low_open=True),
        Param("height", 10e-3, "m", "box height H for genesis", float, low=0.0, low_open=True),
        Param("platen_speed", 1e-4, "m/s", "top platen speed (seed: 0.1 mm/s)", float, low=0.0, low_open=True),
        Param(
            "max_inertial_number",
            0.0,
            "-",
            "if > 0, raise the platen speed up to the value whose inertial number at the seating stress equals this (quasi-static below 1e-3); reported as platen_speedup",
            float,
            low=0.0,
            high=1e-3,
        ),
        Param(
            "mode",
            "confined",
            "-",
            "confined (side walls stay) or unconfined (side walls removed after genesis)",
            str,
            choices=("confined", "unconfined"),
        ),
        Param(
            "max_strain",
            0.1,
            "-",
            "strain at which the test stops: by default the end of the modulus fit (0-0.1); further on, a confined specimen's linear contacts overlap towards the failure limit of half a radius (frictionless, 20 mm × 10 mm: failed at 0.15-0.18); contact_law=tatara fails at 1.4 radii (docs/large-strain.md)",
            float,
            low=0.0,
            high=0.9,
            low_open=True,
        ),
        Param("strain_increment", 1e-3, "-", "strain between curve samples", float, low=1e-5, high=0.1),
        Param(
            "seating_stress",
            0.0,
            "Pa",
            "platen stress at which strain counting starts; 0 = the specimen's mean gravity stress ρg(1-n)H0/2",
            float,
            low=0.0,
        ),
        Param(
            "settle_tolerance",
            1e-3,
            "-",
            "mean unbalanced force / mean weight that ends settling",
            float,
            low=0.0,
            low_open=True,
        ),
        Param(
            "platen_friction",
            -1.0,
            "-",
            "friction coefficient of the two platens during the test; < 0: same as wall_friction",
            float,
            low=-1.0,
        ),
        Param(
            "loading",
            "compression",
            "-",
            "compression: the top platen moves down at platen_speed and the curve is axial strain against axial stress; shear: once seated, the top platen holds its height and moves sideways at platen_speed, and the curve is shear strain (platen displacement / H0) against the shear stress on it (so modulus_Pa is a shear modulus, peak_stress_Pa a shear strength), with the platen's normal stress reported as normal_stress_Pa",
            str,
            choices=("compression", "shear"),
        ),
        Param(
            "trim",
            0.0,
            "m",
            "cut the specimen flat after genesis: discs reaching above its highest point minus this depth are removed, as a gel specimen is cut flat for a test, so the platen meets a level surface; 0 = off",
            float,
            low=0.0,
        ),
        Param(
            "packing",
            "",
            "-",
            "CSV of x,y,r [m] to start from instead of genesis (empty: generate); re-settled under gravity at this run's contact law (its friction, local damping and cohesion) and time step, for at most 5 fall times or 20 000 steps, whichever is more; resettle_unbalanced, resettle_capped and resettle_steps report how far it got",
            str,
        ),
    )
)


QUASI_STATIC_INERTIAL = 1e-3  # GDR MiDi (2004): inertial number below 1e-3 is the quasi-static regime


def is_quasi_static(inertial_numbers) -> bool:
    """True when every sampled inertial number is at most 1e-3.

    The bound is inclusive with the 0.1 % allowance of the platen's float32 speed: a platen
    set to ``max_inertial_number=1e-3`` runs at 1e-3 within round-off and must count as
    quasi-static.
    """
    values = np.asarray(inertial_numbers, dtype=np.float64)
    return bool(values.size and values.max() <= QUASI_STATIC_INERTIAL * (1.0 + 1e-3))


@wp.func
def quasi_static_speed(
    nominal: float, target_inertial: float, height: float, mean_radius: float, density: float, pressure: float
):
    """Fastest platen speed [m/s] whose inertial number I = (v/H) d sqrt(ρ/p) equals the target (never below nominal)."""
    if target_inertial <= 0.0 or pressure <= 0.0:
        return nominal
    return wp.max(nominal, target_inertial * height / (2.0 * mean_radius * wp.sqrt(density / pressure)))


@wp.struct
class CompressionConfig:
    """Model: one compression world's test, fixed for the run (SI units; steps are counts)."""

    genesis: GenesisConfig
    floater_rounds: int  # floater treatment rounds after settling (0: none)
    floater_every: int  # steps between floater rounds
    top_wall: int  # the top platen's wall index (global in the batch)
    left_wall: int  # the side walls' indices
    right_wall: int
    bottom_wall: int  # the bottom platen's
    unconfined: int  # 1: the side walls go once the specimen is made
    samples: int  # curve samples at most
    genesis_only: int  # 1: the world stops as its specimen is made (make_packings)
    shear: int  # 1: loading=shear (the seated platen moves sideways)
    resettle: int  # 1: a packing from CSV, re-settled at the test's contact law and step
    width: float  # specimen width L [m]
    y_bottom: float  # the bottom platen's height [m]
    platen_speed: float  # nominal platen speed [m/s]
    max_strain: float  # strain that ends the test [-]
    strain_increment: float  # strain between curve samples [-]
    max_growth: float  # largest radius factor a floater grows to [-]
    floater_growth: float  # radius factor per floater round [-]
    seating_stress: float  # platen stress that starts strain counting [Pa]; <= 0: the mean gravity stress
    max_inertial_number: float  # target of the quasi-static speed-up [-]; 0: none
    mean_radius: float  # mean particle radius [m]
    platen_friction: float  # friction of the platens during the test [-]; < 0: the wall friction
    trim: float  # depth of the flat cut below the specimen's top [m]; 0: none


@wp.struct
class CompressionProgress:
    """State: one compression world's phase and the test's references (SI units)."""

    phase: int  # GROW, SETTLE, FLOAT, LOAD
    phase_step: int  # steps in the phase so far
    sample: int  # curve samples taken
    floater_round: int  # floater rounds done
    settle_steps: int  # steps the settle (a packing's re-settle) took
    bonds_sampled: int  # curve samples whose broken-bond count track_bonds recorded
    h0: float  # specimen height [m]: at the end of genesis, then as seated
    porosity: float  # at the end of genesis [-]
    coordination: float  # contacts per particle at the end of genesis [-]
    floaters: float  # fraction of particles with fewer than 3 contacts at the last floater round [-]
    unbalanced: float  # last mean unbalanced force / mean weight [-]
    seating_stress: float  # seating stress used [Pa]
    seating_strain: float  # strain from the platen's start at the specimen's top to seating [-]
    platen_speed: float  # platen speed used [m/s] (after any quasi-static speed-up)
    normal_stress: float  # in shear: the platen's normal stress at the last step [Pa]


@wp.kernel
def update_compression_worlds(
    parts: ParticleArrays,
    mat: MaterialArrays,
    ctl: PhaseArrays,
    walls: WallArrays,
    world_time: wp.array(dtype=wp.float64),
    cfg: wp.array(dtype=CompressionConfig),
    # outputs
    world_status: wp.array(dtype=int),
    progress: wp.array(dtype=CompressionProgress),
    world_seated: wp.array(dtype=int),  # 1 once the platen carries the seating stress (track_largest_overlap reads it)
    curve: wp.array2d(dtype=wp.vec2),
):
    w = wp.tid()
    if world_status[w] != 0:
        return
    c = cfg[w]
    st = progress[w]  # a copy: written back at each return
    phase = st.phase
    ps = st.phase_step + 1
    st.phase_step = ps
    start = parts.start[w]
    count = parts.count[w]
    rho = mat.density[w]
    th = mat.thickness[w]
    g = mat.gravity[w]

    if phase < 2:
        # made dry and frictionless; cohesion and friction belong to the test's contact law
        gen = genesis_phase(w, phase, ps, c.genesis, parts, mat, ctl)
        if c.resettle != 0:
            # a packing read from CSV re-settles at the test's friction, damping, cohesion and
            # step: a frictional packing, settled frictionless, would collapse into a denser one
            start_test_law(w, c.genesis, mat, ctl)
            ctl.ext_on[w] = 1
        if gen[1] >= 0.0:
            st.unbalanced = gen[1]
        if gen[0] > 0.0:
            if phase == 1:
                st.settle_steps = ps
            st.phase = phase + 1
            st.phase_step = 0
    elif phase == 2:
        quiet = int(1)
        if ps % c.floater_every == 0 and c.floater_rounds > 0:
            # a floater round (and the end of genesis) waits for the last round's growth to
            # settle, for at most one fall time: grown discs push their neighbours apart and,
            # with stiff contacts, launch some, and a disc in flight must not set the top
            ratio = unbalanced_force_ratio(w, parts, mat, g)
            st.unbalanced = ratio
            if ratio >= c.genesis.settle_tolerance and ps < c.genesis.min_settle_steps:
                quiet = 0
        if ps % c.floater_every == 0 and quiet != 0:
            st.phase_step = 0
            floaters = int(0)
            for k in range(count):
                i = start + k
                if parts.active[i] != 0 and parts.ncontact[i] < 3:
                    floaters += 1
                    if st.floater_round < c.floater_rounds:
                        parts.growth[i] = wp.min(parts.growth[i] * c.floater_growth, c.max_growth)
            st.floaters = float(floaters) / float(wp.max(count, 1))
            st.floater_round = st.floater_round + 1
            if floaters == 0 or st.floater_round > c.floater_rounds:
                # specimen made: place the platen on it, switch to the test's contact law
                if c.trim > 0.0:
                    # cut flat: a random packing's free surface is rough on the scale of a
                    # diameter, and the few highest discs would carry the platen's first load.
                    # The coordination below still counts the new surface discs' last-step
                    # contacts with removed discs (a small overstatement, not corrected)
                    cut = float(-1e30)
                    for k in range(count):
                        i = start + k
                        if parts.active[i] != 0:
                            cut = wp.max(cut, parts.x[i][1] + parts.radius[i])
                    cut -= c.trim
                    for k in range(count):
                        i = start + k
                        if parts.active[i] != 0 and parts.x[i][1] + parts.radius[i] > cut:
                            parts.active[i] = 0
                top = float(-1e30)
                area = float(0.0)
                nc = int(0)
                na = int(0)
                for k in range(count):
                    i = start + k
                    if parts.active[i] != 0:
                        r = parts.radius[i]
                        top = wp.max(top, parts.x[i][1] + r)
                        area += wp.pi * r * r
                        nc += parts.ncontact[i]
                        na += 1
                yb = c.y_bottom
                h0 = top - yb
                tw = c.top_wall
                if c.unconfined != 0:
                    walls.active[c.left_wall] = 0
                    walls.active[c.right_wall] = 0
                st.h0 = h0
                st.porosity = 1.0 - area / (c.width * h0)
                st.coordination = float(nc) / float(wp.max(na, 1))
                seat = c.seating_stress
                if seat <= 0.0:
                    seat = 0.5 * rho * g * (1.0 - st.porosity) * h0
                st.seating_stress = seat
                # optional quasi-static speed-up, from the approach on: the fastest platen
                # whose inertial number I = (v/H0) d sqrt(ρ/p) at the seating stress p equals
                # the target (approaching at a slow nominal speed could take longer than the test)
                speed = quasi_static_speed(c.platen_speed, c.max_inertial_number, h0, c.mean_radius, rho, seat)
                restart_wall_at_height(tw, top, world_time[w], wp.vec2(0.0, -speed), walls)
                st.platen_speed = speed
                # quasi-static time scaling: a physical relaxation time shrinks with the speed-up
                ctl.time_scale[w] = c.platen_speed / speed
                start_test_law(w, c.genesis, mat, ctl)
                ctl.ext_on[w] = 1
                if c.platen_friction >= 0.0:
                    walls.mu[tw] = c.platen_friction
                    walls.mu[c.bottom_wall] = c.platen_friction
                st.phase = 3
                st.phase_step = 0
                if c.genesis_only != 0:
                    world_status[w] = 1  # genesis only: the specimen as made, before any platen moves
    else:
        tw = c.top_wall
        h = walls.p0[tw][1] - c.y_bottom
        stress = walls.f[tw][1] / (c.width * th)
        if world_seated[w] == 0:
            # seating: strain counts from the moment the platen carries the seating
            # stress, so the rough free surface does not pass for a soft material
            if stress < st.seating_stress:
                progress[w] = st
                return
            world_seated[w] = 1
            st.seating_strain = (st.h0 - h) / st.h0
            st.h0 = h
            # the seated height is the test's H0: the speed-up is set again from it
            speed = st.platen_speed
            rescale = c.max_inertial_number > 0.0 and st.seating_stress > 0.0
            if rescale:
                speed = quasi_static_speed(
                    c.platen_speed, c.max_inertial_number, h, c.mean_radius, rho, st.seating_stress
                )
                st.platen_speed = speed
                ctl.time_scale[w] = c.platen_speed / speed
            if c.shear != 0:
                # shear: the platen holds the seated height and moves sideways; the shear
                # strain counts from here (the anchor is the platen's x at this moment)
                restart_wall_at_height(tw, walls.p0[tw][1], world_time[w], wp.vec2(speed, 0.0), walls)
            elif rescale:
                restart_wall_at_height(tw, walls.p0[tw][1], world_time[w], wp.vec2(0.0, -speed), walls)
        h0 = st.h0
        strain = (h0 - h) / h0
        if c.shear != 0:
            # the particles' force on the platen opposes its motion (+x)
            st.normal_stress = stress
            strain = (walls.p0[tw][0] - walls.anchor0[tw][0]) / h0
            stress = -walls.f[tw][0] / (c.width * th)
        k = st.sample
        if k < c.samples and strain >= float(k) * c.strain_increment:
            curve[w, k] = wp.vec2(strain, stress)
            st.sample = k + 1
        if strain >= c.max_strain or st.sample >= c.samples:
            world_status[w] = 1
    progress[w] = st


@wp.kernel
def track_bonds(
    world_bonds_broken: wp.array(dtype=int),
    # outputs
    progress: wp.array(dtype=CompressionProgress),
    world_bond_form: wp.array(dtype=int),
    curve_bonds: wp.array2d(dtype=int),
):
    # bond a specimen once it is made (the step genesis ends in: the next step forms them from
    # its neighbour rows, before the platen has moved a step), as PFC bonds an assembly; and
    # record the broken count with each curve sample the scenario takes
    w = wp.tid()
    if progress[w].phase == LOAD_PHASE and world_bond_form[w] == 0:
        world_bond_form[w] = 1
    k = progress[w].sample
    if k > progress[w].bonds_sampled:
        curve_bonds[w, k - 1] = world_bonds_broken[w]
        progress[w].bonds_sampled = k


class _World:
    """Host-side description of one compression world.

    ``cfg``: its CompressionConfig as field name → value (float64 host values, wall indices
    the world's own), for the device (struct_array) and for the metrics.
    """

    def __init__(self, spec: WorldSpec, cfg: dict, params: dict, case: Case):
        self.spec, self.cfg, self.params, self.case = spec, cfg, params, case


def _build(case: Case) -> _World:
    p = case.params
    mat = material_from(p)
    L, H = p["width"], p["height"]
    rng = np.random.default_rng(case.seed)
    if p["packing"]:
        text = case.inputs.get("packing")  # the content, from a service; else a local file's path
        x, radii = parse_packing(text) if text is not None else read_packing(p["packing"])
        s0, grow, relax = 1.0, 0, 1
        if x[:, 0].min() < 0 or x[:, 0].max() > L or x[:, 1].min() < 0 or x[:, 1].max() > H:
            raise ValueError(
                f"packing: particle centres must lie inside the box 0 <= x <= width ({L} m), 0 <= y <= height ({H} m)"
            )
    else:
        r, s = p["radius"], p["radius_spread"]
        n = p["particles"] or particle_count(L * H, p["porosity"], r, s)
        radii = random_radii(rng, n, r, s)
        x, s0 = jittered_positions(rng, radii, (0.0, 0.0), (L, H))
        grow, relax = 2000, 1000
    rmin, rmax = float(radii.min()), float(radii.max())
    dt_gen, dt = time_steps(p["timestep_factor"], mat, rmin, rmax)
    bonds = bonds_from(p)
    if bonds is not None:
        # bonds form at the end of genesis: only the test's step carries their stiffness
        dt = p["timestep_factor"] * bonded_timestep(mat, bonds, rmin, rmax)
    ext = 0.5 * L
    walls = np.array(
        [
            [-ext, 0.0, L + ext, 0.0],  # bottom platen (fixed)
            [0.0, 0.0, 0.0, 1.5 * H],  # left
            [L, 0.0, L, 1.5 * H],  # right
            [-ext, H, L + ext, H],  # top platen
        ]
    )
    unconfined = p["mode"] == "unconfined"
    lo = (-ext - 4 * rmax, -0.25 * H)
    hi = (L + ext + 4 * rmax, 1.6 * H)
    g = max(mat.gravity, 1e-12)
    fall = math.sqrt(2.0 * H / g)
    check = 100
    # a packing read from CSV re-settles at the test's contact law (friction and damping
    # included), hence at the test's step
    dt_settle = dt if p["packing"] else dt_gen
    min_settle = int(fall / dt_settle) if mat.gravity > 0 else check
    # a packing read from CSV is settled already and only re-settles at this run's contact
    # law. At a stiffer E_c than it was made at, creep keeps the unbalanced force a few 1e-3
    # of the weight for tens of thousands of steps (measured, frictionless: 0.006 after 20 000
    # steps at 30 kPa from a 5.5 kPa packing, 0.002 after 82 000), and in a batch the slowest
    # world sets everyone's pace; so its re-settle ends after 5 fall times (or the 20 000-step
    # floor) at the latest, and the metrics say how far it got (resettle_unbalanced)
    max_settle = max((5 if p["packing"] else 20) * min_settle, 20000)
    load_steps = int(p["max_strain"] * H / (p["platen_speed"] * dt))
    samples = int(math.floor(p["max_strain"] / p["strain_increment"] + 1e-9)) + 1
    coh = cohesion_from(p, p["porosity"])
    cfg = {
        "genesis": genesis_config(
            grow, relax, check, min_settle, max_settle, s0, p["settle_tolerance"], GENESIS_DAMPING, dt, coh
        ),
        "floater_rounds": 10 if not p["packing"] else 0,
        "floater_every": 200,
        "bottom_wall": 0,
        "left_wall": 1,
        "right_wall": 2,
        "top_wall": 3,
        "unconfined": int(unconfined),
        "samples": samples,
        "genesis_only": 0,
        "shear": int(p["loading"] == "shear"),
        "resettle": int(bool(p["packing"])),
        "width": L,
        "y_bottom": 0.0,
        "platen_speed": p["platen_speed"],
        "max_strain": p["max_strain"],
        "strain_increment": p["strain_increment"],
        "max_growth": MAX_GROWTH,
        "floater_growth": FLOATER_GROWTH_STEP,
        "seating_stress": p["seating_stress"],
        "max_inertial_number": p["max_inertial_number"],
        "mean_radius": float(radii.mean()),
        "platen_friction": p["platen_friction"],
        "trim": p["trim"],
    }
    spec = WorldSpec(
        mat,
        x,
        radii,
        lo=lo,
        hi=hi,
        dt=dt_settle,
        walls=walls,
        radius_scale=s0,
        max_growth=MAX_GROWTH,
        escape_remove=unconfined,
        cohesion=coh,
        bonds=bonds,
    )
    wd = _World(spec, cfg, p, case)
    # seating may take the platen down the whole box: unconfined and near frictionless, a
    # specimen spreads to a few grains' height once its side walls go
    seat_steps = int(H / (p["platen_speed"] * dt))
    # each floater check (the rounds and the last one) may wait up to one fall time, to the next check
    float_steps = (cfg["floater_rounds"] + 2) * (min_settle + cfg["floater_every"])
    spec.max_steps = grow + relax + max_settle + float_steps + int(1.3 * load_steps) + seat_steps + 1000
    return wd


class CompressionBatch:
    """The device side of a compression batch: arrays, the per-world kernel, collection."""

    def __init__(self, worlds: list[_World], device: str):
        from ..model import Batch
        from ..solver import Simulator

        self.worlds = worlds
        self.device = device
        self.batch = batch = Batch([w.spec for w in worlds], device=device)
        W = len(worlds)
        # per-world configuration, wall indices made global in the batch
        self.cfg = global_walls([w.cfg for w in worlds], batch.model.np_world_wall_start, WALLS)
        self.config = struct_array(CompressionConfig, self.cfg, device)
        S = max(c["samples"] for c in self.cfg)
        batch.control.world_ext_on.zero_()  # model extensions act in the test, not while the specimen is made
        # per-world progress: a packing from CSV starts at its re-settle
        self.progress = struct_array(
            CompressionProgress, [{"phase": SETTLE if w.params["packing"] else GROW} for w in worlds], device, True
        )
        self.seated = wp.zeros(W, dtype=int, device=device)  # 1 once the platen carries the seating stress
        self.curve = wp.zeros((W, S), dtype=wp.vec2, device=device)
        self.overlap_max = wp.zeros(W, dtype=float, device=device)
        if batch.bonds is not None:
            self.curve_bonds = wp.zeros((W, S), dtype=int, device=device)
        self._updates = 0
        # the platens' own friction is set on the device, at loading
        self.views = scenario_views(batch)  # the update kernel's Model/State/Control arrays
        self.sim = Simulator(batch, self.update, wall_friction=any(w.params["platen_friction"] >= 0 for w in worlds))
        self.max_steps = max(w.spec.max_steps for w in worlds)

    def update(self, sim) -> None:
        b = sim.b
        wp.launch(
            update_compression_worlds,
            b.world_count,
            inputs=[
                *self.views,
                b.state.world_time,
                self.config,
            ],
            outputs=[
                b.state.world_status,
                self.progress,
                self.seated,
                self.curve,
            ],
            device=self.device,
        )
        if b.bonds is not None:
            wp.launch(
                track_bonds,
                b.world_count,
                inputs=[b.bonds.world_broken],
                outputs=[self.progress, b.bonds.world_form, self.curve_bonds],
                device=self.device,
            )
        # inside the captured step, every OVERLAP_EVERY steps: chunk ends (200 steps on CPU,
        # 1000 on CUDA) would miss a peak in between, and per step would cost the step
        self._updates += 1
        if self._updates % OVERLAP_EVERY == 0:
            self.track_overlap()

    def run_genesis(self, limit: int, chunk: int) -> int:
        """Step until every world is loading (or has stopped), at most ``limit`` steps; returns the steps taken."""
        taken = 0
        while taken < limit:
            self.sim.steps(chunk)
            taken += chunk
            phase = self.progress.numpy()["phase"]
            status = self.batch.state.world_status.numpy()
            if np.all((phase == LOAD) | (status != 0)):
                break
        return taken

    def run(self, progress=None) -> float:
        # the largest overlap is tracked once more, in the state each world stopped in
        return run_sampled_batch(self, LOAD, "compression", progress, self.track_overlap)

    def track_overlap(self) -> None:
        """Fold the present state's largest overlap into ``overlap_max``, for the seated worlds."""
        b = self.batch
        wp.launch(
            track_largest_overlap,
            b.particle_count,
            inputs=[
                b.model.particle_world,
                b.state.particle_active,
                b.state.particle_x,
                b.state.particle_radius,
                self.seated,
                b.state.nbr_count,
                b.state.nbr_index,
                b.model.world_wall_start,
                b.model.world_wall_count,
                b.control.wall_p0,
                b.control.wall_p1,
                b.control.wall_active,
            ],
            outputs=[self.overlap_max],
            device=self.device,
        )

    def collect(self, wall: float) -> list[dict]:
        batch, sim, worlds = self.batch, self.sim, self.worlds
        status = batch.state.world_status.numpy()
        reasons = sim.failure_reasons()
        steps = batch.state.world_step.numpy()
        st = self.progress.numpy()
        cv = self.curve.numpy()
        om = self.overlap_max.numpy()
        active = batch.state.particle_active.numpy()
        wall_p0, wall_a0 = batch.control.wall_p0.numpy(), batch.control.wall_anchor0.numpy()
        if batch.bonds is not None:
            cb_all = self.curve_bonds.numpy()
            formed, broken = batch.bonds.world_formed.numpy(), batch.bonds.world_broken.numpy()
        outs = []
        for k, w in enumerate(worlds):
            n_s = int(st["sample"][k])
            strain = cv[k, :n_s, 0].astype(float)
            stress = cv[k, :n_s, 1].astype(float)
            if status[k] != 1 and n_s == 0:
                outs.append({"status": "failed", "error": reasons[k], "metrics": {"steps": int(steps[k])}})
                continue
            # a world that failed while loading keeps its curve to the failure: the step it
            # fails in records no sample (the freeze comes before the scenario's update)
            m = curve_metrics(strain, stress)
            p = w.params
            h0 = float(st["h0"][k])
            if status[k] != 1:
                m.update(partial_curve_metrics(strain))
                # its walls froze with it: the platen tells the strain of the failure itself
                tw = self.cfg[k]["top_wall"]
                if p["loading"] == "shear":
                    m["failed_at_strain"] = float(wall_p0[tw, 0] - wall_a0[tw, 0]) / h0
                else:
                    m["failed_at_strain"] = (h0 - float(wall_p0[tw, 1] - w.cfg["y_bottom"])) / h0
            # inertial number I = ε̇ d sqrt(ρ/p), p the platen's normal stress (in shear the
            # curve is τ, so its last normal stress) and at least the seating stress (by
            # default the specimen's mean gravity stress)
            normal = np.full_like(stress, float(st["normal_stress"][k])) if p["loading"] == "shear" else np.abs(stress)
            pressure = np.maximum(normal, max(float(st["seating_stress"][k]), 1e-12))
            speed = float(st["platen_speed"][k])
            rate = speed / h0
            inertial = rate * 2 * float(w.cfg["mean_radius"]) * np.sqrt(p["density"] / pressure)
            s0 = batch.model.np_world_particle_start[k]
            kept = int(active[s0 : s0 + batch.model.np_world_particle_count[k]].sum())
            m.update(
                {
                    "porosity_reached": float(st["porosity"][k]),
                    "coordination": float(st["coordination"][k]),
                    "floater_fraction": float(st["floaters"][k]),
                    "settle_unbalanced_ratio": float(st["unbalanced"][k]),
                    "seating_stress_Pa": float(st["seating_stress"][k]),
                    "seating_strain": float(st["seating_strain"][k]),
                    "height_m": h0,
                    "particle_count": kept,
                    "particles_trimmed": int(w.spec.n) - kept,
                    "dt_s": float(w.cfg["genesis"]["dt_test"]),
                    "genesis_dt_s": float(w.spec.dt),
                    "steps": int(steps[k]),
                    "particle_steps": int(steps[k]) * int(w.spec.n),
                    "wall_time_s": wall,
                    "strain_rate_per_s": rate,
                    "platen_speed_used_m_per_s": speed,
                    "platen_speedup": speed / p["platen_speed"],
                    "water_content_used": float(w.spec.cohesion.water_content) if w.spec.cohesion else 0.0,
                    "inertial_number_max": float(inertial.max()) if len(inertial) else float("nan"),
                    "quasi_static": is_quasi_static(inertial),
                    "max_overlap": float(om[k]),
                }
            )
            if p["loading"] == "shear":
                m["normal_stress_Pa"] = float(st["normal_stress"][k])
            if p["packing"]:
                # how far the re-settle of a packing from CSV got: the unbalanced force over the
                # weight at its end, and whether its step cap ended it before settle_tolerance
                m["resettle_unbalanced"] = float(st["unbalanced"][k])
                m["resettle_capped"] = bool(st["unbalanced"][k] >= p["settle_tolerance"])
                m["resettle_steps"] = int(st["settle_steps"][k])
            series = {"stress_strain": {"strain": strain.tolist(), "stress_Pa": stress.tolist()}}
            if w.spec.bonds is not None:
                m.update(bond_metrics(strain, stress, int(formed[k]), int(broken[k])))
                series["stress_strain"]["bonds_broken"] = cb_all[k, :n_s].astype(int).tolist()
            if status[k] == 1:
                outs.append({"status": "done", "metrics": m, "series": series})
            else:
                outs.append({"status": "failed", "error": reasons[k], "metrics": m, "series": series})
        return outs


def make_packings(cases: list[Case], device: str, folder) -> list[str]:
    """Run genesis only (grow, settle, floaters) for each case; write each packing as x,y,r CSV [m].

    A study that varies contact parameters can then start every sample from the same
    packings (``packing`` parameter), so the packing does not change with the parameters.
    """
    from pathlib import Path

    # each world stops the moment its genesis ends: in a batch, worlds that finish early would
    # otherwise be loaded by their platens (and an unconfined one spread without its side
    # walls) while the others finish
    worlds = [_build(c) for c in cases]
    for w in worlds:
        w.cfg["genesis_only"] = 1
    cb = CompressionBatch(worlds, device)
    cb.run_genesis(cb.max_steps, 200 if device == "cpu" else 1000)
    status = cb.batch.state.world_status.numpy()
    reasons = cb.sim.failure_reasons()
    x = cb.batch.state.particle_x.numpy()
    r = cb.batch.state.particle_radius.numpy()
    active = cb.batch.state.particle_active.numpy()
    out = []
    for k, c in enumerate(cases):
        if status[k] not in (0, 1):
            raise RuntimeError(f"genesis of case {c.id} failed: {reasons[k]}")
        s0, n = cb.batch.model.np_world_particle_start[k], cb.batch.model.np_world_particle_count[k]
        sel = slice(s0, s0 + n)
        keep = active[sel] != 0
        path = Path(folder) / f"packing_{k}.csv"
        rows = np.column_stack([x[sel][keep].astype(float), r[sel][keep].astype(float)])
        np.savetxt(path, rows, delimiter=",", header="x,y,r", comments="", fmt="%.9e")
        out.append(str(path))
    return out


def _simulate(worlds: list[_World], device: str, progress):
    cb = CompressionBatch(worlds, device)
    wall = cb.run(progress)
    return cb.collect(wall)


def fit_slope(strain: np.ndarray, stress: np.ndarray, upper: float) -> float:
    """Least-squares slope of σ(ε) over 0 <= ε <= upper [Pa] (seed's modulus method).

    A sample is taken at the first step whose strain reaches its target k·Δε, so the one for
    ``upper`` lies just above it (by a step's platen travel, and float32's 0.1 is 0.1000000015):
    the window reaches half a sample spacing past ``upper`` to include it.
    """
    slack = 0.5 * float(np.min(np.diff(strain))) if len(strain) > 1 else 0.0
    sel = (strain >= 0) & (strain <= upper + slack)
    if np.count_nonzero(sel) < 3:
        return float("nan")
    A = np.vstack([strain[sel], np.ones(np.count_nonzero(sel))]).T
    slope, _ = np.linalg.lstsq(A, stress[sel], rcond=None)[0]
    return float(slope)


# each modulus metric and the strain its least-squares fit runs to (SPEC §6; 1 % for the convergence study)
MODULUS_FITS = (("modulus_Pa", 0.1), ("modulus_1pct_Pa", 0.01))


def curve_metrics(strain: np.ndarray, stress: np.ndarray) -> dict:
    """Modulus (0-0.1 and 0-0.01), peak and residual strength from a stress-strain curve."""
    if len(strain) == 0:
        return {
            **{key: float("nan") for key, _ in MODULUS_FITS},
            "peak_stress_Pa": float("nan"),
            "residual_stress_Pa": float("nan"),
        }
    peak = int(np.argmax(stress))
    tail = strain >= strain[-1] - 0.05 * max(strain[-1], 1e-12)
    return {
        **{key: fit_slope(strain, stress, upper) for key, upper in MODULUS_FITS},
        "peak_stress_Pa": float(stress[peak]),
        "peak_strain": float(strain[peak]),
        "residual_stress_Pa": float(stress[tail].mean()),
        "final_strain": float(strain[-1]),
    }


SOFTENING = 0.2  # a peak is a failure when the stress after it falls below (1 - 0.2) of it


SEATED = 2.0  # a failure peak carries at least this many times the stress strain counting began at


def bond_metrics(strain: np.ndarray, stress: np.ndarray, formed: int, broken: int) -> dict:
    """A bonded specimen's failure: bonds formed and broken, and the peak it fails at.

    The failure is the first peak the curve softens from (after it the stress falls below
    (1 - ``SOFTENING``) of it) that carries at least ``SEATED`` times the curve's first
    stress, the seating stress at which strain counting began: a smaller peak is seating (a
    grain of the rough top breaks off and the platen loses the specimen for a while).
    ``failure_strain`` is its strain, ``failure_stress_Pa`` its stress, the UCS of an
    unconfined specimen; ``peak_stress_Pa`` is the largest stress of the test, larger where
    the platen later compacts the debris past it. NaN where the curve never softens.
    """
    fail_strain = fail_stress = float("nan")
    s = np.asarray(stress, dtype=float)
    if len(s) > 1:
        after = np.minimum.accumulate(s[::-1])[::-1][1:]  # the lowest stress after each sample
        soft = np.nonzero((s[:-1] > SEATED * max(s[0], 0.0)) & (after < (1.0 - SOFTENING) * s[:-1]))[0]
        if len(soft):
            # the first softening run's own top: the highest sample before the stress falls
            first = int(soft[0])
            drop = first + 1 + int(np.argmax(s[first + 1 :] < (1.0 - SOFTENING) * s[first]))
            peak = first + int(np.argmax(s[first:drop]))
            fail_strain, fail_stress = float(strain[peak]), float(s[peak])
    return {
        "bonds_formed": formed,
        "bonds_broken": broken,
        "bonds_broken_fraction": broken / formed if formed else float("nan"),
        "failure_strain": fail_strain,
        "failure_stress_Pa": fail_stress,
    }


def partial_curve_metrics(strain: np.ndarray) -> dict:
    """What a curve cut short by a failure does not support: a modulus fit whose range it does
    not cover (NaN), and the residual strength (NaN; the peak stays: the largest stress reached)."""
    reached = float(strain[-1]) if len(strain) else 0.0
    out = {"residual_stress_Pa": float("nan")}
    for key, upper in MODULUS_FITS:
        if reached < upper * (1 - 1e-6):
            out[key] = float("nan")
    return out


class CompressionScenario(Scenario):
    name = "compression"
    takes_snapshots = True
    description = (
        "Uniaxial compression of a 2D hydrogel specimen (seed §3.3-3.6): stress-strain curve, modulus, strength."
    )
    params = PARAMS
    series_columns = {"stress_strain": ("strain", "stress_Pa")}

    def check(self, p):
        require(
            p["radius"] * (1 + p["radius_spread"]) * 4 < min(p["width"], p["height"]),
            "radius",
            f"particles of radius {p['radius']:g} m do not fit a box of {p['width']:g} m × {p['height']:g} m (need at least 4 diameters)",
        )
        if not p["packing"]:  # a packing brings its own particles
            check_fill(p, p["width"] * p["height"], f"{p['width']:g} m × {p['height']:g} m box (width × height)")
        require(p["strain_increment"] < p["max_strain"], "strain_increment", "must be smaller than max_strain")
        require(
            p["trim"] < p["height"] / 2,
            "trim",
            f"a cut {p['trim']:g} m deep would remove half the {p['height']:g} m box's specimen or more",
        )
        # the top platen overhangs the box by width/2 on each side: in shear it must still cover
        # the specimen at the end (its displacement is at most max_strain × the box height)
        require(
            p["loading"] != "shear" or p["max_strain"] * p["height"] < 0.5 * p["width"],
            "max_strain",
            f"in shear the top platen would move {p['max_strain'] * p['height']:g} m, past its {0.5 * p['width']:g} m overhang, and uncover the specimen",
        )

    def implied_particles(self, p):
        return implied_particles(p, p["width"] * p["height"])  # a packing's own count is its number of rows

    def build(self, case):
        return _build(case)

    def run(self, cases, device="cpu", progress=None):
        return run_batch(cases, _build, _simulate, device, progress)
