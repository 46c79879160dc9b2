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

from .. import kernels_contact as kc
from .. import snapshots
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
from ..kernels_genesis import genesis_phase, start_test_law, unbalanced_force_ratio
from ..kernels_sampling import track_largest_overlap
from ..model import WorldSpec, bonded_timestep
from ..params import Param, cohesion_from, cohesion_params, material_from, material_params
from ..solver import restart_wall_at_height
from .base import Case, Scenario, require
from .common import run_batch, time_steps

wp.set_module_options({"enable_backward": False})  # no gradients are taken: skip compiling the adjoint kernels

GROW, SETTLE, FLOAT, LOAD = 0, 1, 2, 3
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


@wp.kernel
def update_compression_worlds(
    world_particle_start: wp.array(dtype=int),
    world_particle_count: wp.array(dtype=int),
    particle_active: wp.array(dtype=int),
    particle_x: wp.array(dtype=wp.vec2),
    particle_radius: wp.array(dtype=float),
    particle_radius0: wp.array(dtype=float),
    particle_f: wp.array(dtype=wp.vec2),
    particle_ncontact: wp.array(dtype=int),
    world_density: wp.array(dtype=float),
    world_thickness: wp.array(dtype=float),
    world_mass_model: wp.array(dtype=int),
    world_gravity: wp.array(dtype=float),
    world_mu: wp.array(dtype=float),
    world_mu_wall: wp.array(dtype=float),
    world_alpha: wp.array(dtype=float),
    world_time: wp.array(dtype=wp.float64),
    wall_f: wp.array(dtype=wp.vec2),
    cfg_i: wp.array2d(
        dtype=int
    ),  # grow, relax, check, min_settle, max_settle, float_rounds, float_every, top, left, right, unconfined, samples, capillary, vdw, bottom, genesis only, shear, re-settle at the test's law
    cfg_f: wp.array2d(
        dtype=float
    ),  # s0, tol, width, y_bottom, speed, max_strain, d_strain, max_growth, genesis damping, floater growth step, seating stress, target inertial number, mean radius, platen friction, test dt, trim depth
    # outputs
    world_status: wp.array(dtype=int),
    world_gravity_now: wp.array(dtype=float),
    world_mu_now: wp.array(dtype=float),
    world_mu_wall_now: wp.array(dtype=float),
    world_alpha_now: wp.array(dtype=float),
    world_radius_scale: wp.array(dtype=float),
    particle_growth: wp.array(dtype=float),
    wall_anchor0: wp.array(dtype=wp.vec2),
    wall_anchor1: wp.array(dtype=wp.vec2),
    wall_t0: wp.array(dtype=wp.float64),
    wall_v: wp.array(dtype=wp.vec2),
    wall_p0: wp.array(dtype=wp.vec2),
    wall_p1: wp.array(dtype=wp.vec2),
    wall_active: wp.array(dtype=int),
    world_capillary: wp.array(dtype=int),
    world_vdw: wp.array(dtype=int),
    world_ext_on: wp.array(dtype=int),
    world_time_scale: wp.array(dtype=float),
    wall_mu: wp.array(dtype=float),
    world_dt: wp.array(dtype=float),
    state_i: wp.array2d(dtype=int),  # phase, phase_step, sample_k, float_round, seated, settle steps
    state_f: wp.array2d(
        dtype=float
    ),  # h0, porosity, coordination, floaters, unbalanced, seating stress, seating strain, platen speed, normal stress in shear
    curve: wp.array2d(dtype=wp.vec2),
):
    w = wp.tid()
    if world_status[w] != 0:
        return
    phase = state_i[w, 0]
    ps = state_i[w, 1] + 1
    state_i[w, 1] = ps
    start = world_particle_start[w]
    count = world_particle_count[w]
    rho = world_density[w]
    th = world_thickness[w]
    mm = world_mass_model[w]
    g = world_gravity[w]

    if phase < 2:
        # made dry and frictionless; cohesion and friction belong to the test's contact law
        gen = genesis_phase(
            w,
            phase,
            ps,
            start,
            count,
            cfg_i[w, 0],
            cfg_i[w, 1],
            cfg_i[w, 2],
            cfg_i[w, 3],
            cfg_i[w, 4],
            cfg_f[w, 0],
            cfg_f[w, 1],
            cfg_f[w, 8],
            g,
            rho,
            th,
            mm,
            particle_active,
            particle_radius0,
            particle_growth,
            particle_f,
            world_radius_scale,
            world_gravity_now,
            world_mu_now,
            world_mu_wall_now,
            world_alpha_now,
            world_capillary,
            world_vdw,
        )
        if cfg_i[w, 17] != 0:
            # a packing read from CSV re-settles at the test's friction, damping, cohesion and
            # step: a frictional packing, settled frictionless, would collapse into a denser one
            start_test_law(
                w,
                cfg_f[w, 14],
                cfg_i[w, 12],
                cfg_i[w, 13],
                world_mu,
                world_mu_wall,
                world_alpha,
                world_dt,
                world_mu_now,
                world_mu_wall_now,
                world_alpha_now,
                world_capillary,
                world_vdw,
            )
            world_ext_on[w] = 1
        if gen[1] >= 0.0:
            state_f[w, 4] = gen[1]
        if gen[0] > 0.0:
            if phase == 1:
                state_i[w, 5] = ps
            state_i[w, 0] = phase + 1
            state_i[w, 1] = 0
    elif phase == 2:
        quiet = int(1)
        if ps % cfg_i[w, 6] == 0 and cfg_i[w, 5] > 0:
            # a floater round (and the end of genesis) waits for the last round's growth to
            # settle, for at most one fall time: grown discs push their neighbours apart and,
            # with stiff contacts, launch some, and a disc in flight must not set the top
            ratio = unbalanced_force_ratio(
                start, count, particle_active, particle_radius0, particle_growth, particle_f, rho, th, mm, g
            )
            state_f[w, 4] = ratio
            if ratio >= cfg_f[w, 1] and ps < cfg_i[w, 3]:
                quiet = 0
        if ps % cfg_i[w, 6] == 0 and quiet != 0:
            state_i[w, 1] = 0
            floaters = int(0)
            for k in range(count):
                i = start + k
                if particle_active[i] != 0 and particle_ncontact[i] < 3:
                    floaters += 1
                    if state_i[w, 3] < cfg_i[w, 5]:
                        particle_growth[i] = wp.min(particle_growth[i] * cfg_f[w, 9], cfg_f[w, 7])
            state_f[w, 3] = float(floaters) / float(wp.max(count, 1))
            state_i[w, 3] = state_i[w, 3] + 1
            if floaters == 0 or state_i[w, 3] > cfg_i[w, 5]:
                # specimen made: place the platen on it, switch to the test's contact law
                if cfg_f[w, 15] > 0.0:
                    # cut flat: a random packing's free surface is rough on the scale of a
                    # diameter, and the few highest discs would carry the platen's first load.
                    # The coordination below still counts the new surface discs' last-step
                    # contacts with removed discs (a small overstatement, not corrected)
                    cut = float(-1e30)
                    for k in range(count):
                        i = start + k
                        if particle_active[i] != 0:
                            cut = wp.max(cut, particle_x[i][1] + particle_radius[i])
                    cut -= cfg_f[w, 15]
                    for k in range(count):
                        i = start + k
                        if particle_active[i] != 0 and particle_x[i][1] + particle_radius[i] > cut:
                            particle_active[i] = 0
                top = float(-1e30)
                area = float(0.0)
                nc = int(0)
                na = int(0)
                for k in range(count):
                    i = start + k
                    if particle_active[i] != 0:
                        r = particle_radius[i]
                        top = wp.max(top, particle_x[i][1] + r)
                        area += wp.pi * r * r
                        nc += particle_ncontact[i]
                        na += 1
                yb = cfg_f[w, 3]
                h0 = top - yb
                tw = cfg_i[w, 7]
                if cfg_i[w, 10] != 0:
                    wall_active[cfg_i[w, 8]] = 0
                    wall_active[cfg_i[w, 9]] = 0
                state_f[w, 0] = h0
                state_f[w, 1] = 1.0 - area / (cfg_f[w, 2] * h0)
                state_f[w, 2] = float(nc) / float(wp.max(na, 1))
                seat = cfg_f[w, 10]
                if seat <= 0.0:
                    seat = 0.5 * rho * g * (1.0 - state_f[w, 1]) * h0
                state_f[w, 5] = seat
                # optional quasi-static speed-up, from the approach on: the fastest platen
                # whose inertial number I = (v/H0) d sqrt(ρ/p) at the seating stress p equals
                # the target (approaching at a slow nominal speed could take longer than the test)
                speed = quasi_static_speed(cfg_f[w, 4], cfg_f[w, 11], h0, cfg_f[w, 12], rho, seat)
                restart_wall_at_height(
                    tw,
                    top,
                    world_time[w],
                    wp.vec2(0.0, -speed),
                    wall_anchor0,
                    wall_anchor1,
                    wall_t0,
                    wall_v,
                    wall_p0,
                    wall_p1,
                )
                state_f[w, 7] = speed
                # quasi-static time scaling: a physical relaxation time shrinks with the speed-up
                world_time_scale[w] = cfg_f[w, 4] / speed
                start_test_law(
                    w,
                    cfg_f[w, 14],
                    cfg_i[w, 12],
                    cfg_i[w, 13],
                    world_mu,
                    world_mu_wall,
                    world_alpha,
                    world_dt,
                    world_mu_now,
                    world_mu_wall_now,
                    world_alpha_now,
                    world_capillary,
                    world_vdw,
                )
                world_ext_on[w] = 1
                if cfg_f[w, 13] >= 0.0:
                    wall_mu[tw] = cfg_f[w, 13]
                    wall_mu[cfg_i[w, 14]] = cfg_f[w, 13]
                state_i[w, 0] = 3
                state_i[w, 1] = 0
                if cfg_i[w, 15] != 0:
                    world_status[w] = 1  # genesis only: the specimen as made, before any platen moves
    else:
        tw = cfg_i[w, 7]
        h = wall_p0[tw][1] - cfg_f[w, 3]
        stress = wall_f[tw][1] / (cfg_f[w, 2] * th)
        if state_i[w, 4] == 0:
            # seating: strain counts from the moment the platen carries the seating
            # stress, so the rough free surface does not pass for a soft material
            if stress < state_f[w, 5]:
                return
            state_i[w, 4] = 1
            state_f[w, 6] = (state_f[w, 0] - h) / state_f[w, 0]
            state_f[w, 0] = h
            # the seated height is the test's H0: the speed-up is set again from it
            speed = state_f[w, 7]
            rescale = cfg_f[w, 11] > 0.0 and state_f[w, 5] > 0.0
            if rescale:
                speed = quasi_static_speed(cfg_f[w, 4], cfg_f[w, 11], h, cfg_f[w, 12], rho, state_f[w, 5])
                state_f[w, 7] = speed
                world_time_scale[w] = cfg_f[w, 4] / speed
            if cfg_i[w, 16] != 0:
                # shear: the platen holds the seated height and moves sideways; the shear
                # strain counts from here (the anchor is the platen's x at this moment)
                restart_wall_at_height(
                    tw,
                    wall_p0[tw][1],
                    world_time[w],
                    wp.vec2(speed, 0.0),
                    wall_anchor0,
                    wall_anchor1,
                    wall_t0,
                    wall_v,
                    wall_p0,
                    wall_p1,
                )
            elif rescale:
                restart_wall_at_height(
                    tw,
                    wall_p0[tw][1],
                    world_time[w],
                    wp.vec2(0.0, -speed),
                    wall_anchor0,
                    wall_anchor1,
                    wall_t0,
                    wall_v,
                    wall_p0,
                    wall_p1,
                )
        h0 = state_f[w, 0]
        strain = (h0 - h) / h0
        if cfg_i[w, 16] != 0:
            # the particles' force on the platen opposes its motion (+x)
            state_f[w, 8] = stress
            strain = (wall_p0[tw][0] - wall_anchor0[tw][0]) / h0
            stress = -wall_f[tw][0] / (cfg_f[w, 2] * th)
        k = state_i[w, 2]
        if k < cfg_i[w, 11] and strain >= float(k) * cfg_f[w, 6]:
            curve[w, k] = wp.vec2(strain, stress)
            state_i[w, 2] = k + 1
        if strain >= cfg_f[w, 5] or state_i[w, 2] >= cfg_i[w, 11]:
            world_status[w] = 1


@wp.kernel
def track_bonds(
    state_i: wp.array2d(dtype=int),
    world_bonds_broken: wp.array(dtype=int),
    # outputs
    world_bond_form: wp.array(dtype=int),
    sampled: wp.array(dtype=int),
    curve_bonds: wp.array2d(dtype=int),
):
    # bond a specimen once it is made (the step genesis ends in: the next step forms them from
    # its neighbour rows, before the platen has moved a step), as PFC bonds an assembly; and
    # record the broken count with each curve sample the scenario takes
    w = wp.tid()
    if state_i[w, 0] == LOAD_PHASE and world_bond_form[w] == 0:
        world_bond_form[w] = 1
    k = state_i[w, 2]
    if k > sampled[w]:
        curve_bonds[w, k - 1] = world_bonds_broken[w]
        sampled[w] = k


class _World:
    """Host-side description of one compression world."""

    def __init__(self, spec: WorldSpec, cfg_i: list[int], cfg_f: list[float], params: dict, case: Case):
        self.spec, self.cfg_i, self.cfg_f, self.params, self.case = spec, cfg_i, cfg_f, params, case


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
    cfg_i = [
        grow,
        relax,
        check,
        min_settle,
        max_settle,
        10 if not p["packing"] else 0,
        200,
        3,
        1,
        2,
        int(unconfined),
        samples,
        int(coh.capillary),
        int(coh.vdw),
        0,
        0,
        int(p["loading"] == "shear"),
        int(bool(p["packing"])),
    ]
    cfg_f = [
        s0,
        p["settle_tolerance"],
        L,
        0.0,
        p["platen_speed"],
        p["max_strain"],
        p["strain_increment"],
        MAX_GROWTH,
        GENESIS_DAMPING,
        FLOATER_GROWTH_STEP,
        p["seating_stress"],
        p["max_inertial_number"],
        float(radii.mean()),
        p["platen_friction"],
        dt,
        p["trim"],
    ]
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
    wd = _World(spec, cfg_i, cfg_f, p, case)
    # seating may take the platen down the whole box: unconfined and near frictionless, a
    # specimen spreads to a few grains' height once its side walls go
    seat_steps = int(H / (p["platen_speed"] * dt))
    # each floater check (the rounds and the last one) may wait up to one fall time, to the next check
    float_steps = (cfg_i[5] + 2) * (min_settle + cfg_i[6])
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
        S = max(w.cfg_i[11] for w in worlds)
        cfg_i = np.array([w.cfg_i for w in worlds], dtype=np.int32)
        cfg_i[:, 7:10] += batch.np_world_wall_start[:, None]  # wall indices are global in the batch
        cfg_i[:, 14] += batch.np_world_wall_start
        batch.world_ext_on.zero_()  # model extensions act in the test, not while the specimen is made
        self.cfg_i = cfg_i
        self.cfg_i_d = wp.array(cfg_i, dtype=int, device=device)
        self.cfg_f_d = wp.array(np.array([w.cfg_f for w in worlds], dtype=np.float32), dtype=float, device=device)
        init_i = np.zeros((W, 6), np.int32)
        for k, w in enumerate(worlds):
            if w.params["packing"]:
                init_i[k, 0] = SETTLE
        self.state_i = wp.array(init_i, dtype=int, device=device)
        self.state_f = wp.zeros((W, 9), dtype=float, device=device)
        self.curve = wp.zeros((W, S), dtype=wp.vec2, device=device)
        self.overlap_max = wp.zeros(W, dtype=float, device=device)
        self.seated = self.state_i[:, 4]  # a view: 1 once the platen carries the seating stress
        if batch.bonds is not None:
            self.bond_sampled = wp.zeros(W, dtype=int, device=device)
            self.curve_bonds = wp.zeros((W, S), dtype=int, device=device)
        self._updates = 0
        self.sim = Simulator(batch, self.update)
        if any(w.params["platen_friction"] >= 0 for w in worlds):
            # the platens' own friction is set on the device, at loading
            self.sim.contact_kernel = kc.contact_kernel(True, True, device)
        self.max_steps = max(w.spec.max_steps for w in worlds)

    def update(self, sim) -> None:
        b = sim.b
        wp.launch(
            update_compression_worlds,
            b.world_count,
            inputs=[
                b.world_particle_start,
                b.world_particle_count,
                b.particle_active,
                b.particle_x,
                b.particle_radius,
                b.particle_radius0,
                b.particle_f,
                b.particle_ncontact,
                b.world_density,
                b.world_thickness,
                b.world_mass_model,
                b.world_gravity,
                b.world_mu,
                b.world_mu_wall,
                b.world_alpha,
                b.world_time,
                b.wall_f,
                self.cfg_i_d,
                self.cfg_f_d,
            ],
            outputs=[
                b.world_status,
                b.world_gravity_now,
                b.world_mu_now,
                b.world_mu_wall_now,
                b.world_alpha_now,
                b.world_radius_scale,
                b.particle_growth,
                b.wall_anchor0,
                b.wall_anchor1,
                b.wall_t0,
                b.wall_v,
                b.wall_p0,
                b.wall_p1,
                b.wall_active,
                b.world_capillary,
                b.world_vdw,
                b.world_ext_on,
                b.world_time_scale,
                b.wall_mu,
                b.world_dt,
                self.state_i,
                self.state_f,
                self.curve,
            ],
            device=self.device,
        )
        if b.bonds is not None:
            wp.launch(
                track_bonds,
                b.world_count,
                inputs=[self.state_i, b.bonds.world_broken],
                outputs=[b.bonds.world_form, self.bond_sampled, self.curve_bonds],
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
            phase = self.state_i.numpy()[:, 0]
            status = self.batch.world_status.numpy()
            if np.all((phase == LOAD) | (status != 0)):
                break
        return taken

    def run(self, progress=None) -> float:
        W = len(self.worlds)
        cfg_i = self.cfg_i

        # snapshots (when asked) at the curve's sample points: their count is state_i[:, 2]
        snap = snapshots.recorder_for(self.batch, [w.case.id for w in self.worlds], lambda: self.state_i.numpy()[:, 2])

        def report(status):
            if snap is not None:
                snap.poll()
            if progress is None:
                return
            st = self.state_i.numpy()
            frac = np.where(
                status != 0,
                1.0,
                np.where(st[:, 0] == LOAD, 0.2 + 0.8 * st[:, 2] / np.maximum(cfg_i[:, 11], 1), 0.2 * st[:, 0] / LOAD),
            )
            progress(float(frac.mean()), f"compression: {int(np.count_nonzero(status))}/{W} worlds finished")

        chunk = 200 if self.device == "cpu" else 1000
        wall = self.sim.run(
            self.max_steps, chunk=chunk, progress=report if progress is not None or snap is not None else None
        )
        self.track_overlap()  # and the state each world stopped in
        if snap is not None:
            snap.finish()
        return wall

    def track_overlap(self) -> None:
        """Fold the present state's largest overlap into ``overlap_max``, for the seated worlds."""
        b = self.batch
        wp.launch(
            track_largest_overlap,
            b.particle_count,
            inputs=[
                b.particle_world,
                b.particle_active,
                b.particle_x,
                b.particle_radius,
                self.seated,
                b.nbr_count,
                b.nbr_index,
                b.world_wall_start,
                b.world_wall_count,
                b.wall_p0,
                b.wall_p1,
                b.wall_active,
            ],
            outputs=[self.overlap_max],
            device=self.device,
        )

    def collect(self, wall: float) -> list[dict]:
        batch, sim, worlds = self.batch, self.sim, self.worlds
        status = batch.world_status.numpy()
        reasons = sim.failure_reasons()
        steps = batch.world_step.numpy()
        sf = self.state_f.numpy()
        si = self.state_i.numpy()
        cv = self.curve.numpy()
        om = self.overlap_max.numpy()
        active = batch.particle_active.numpy()
        wall_p0, wall_a0 = batch.wall_p0.numpy(), batch.wall_anchor0.numpy()
        if batch.bonds is not None:
            cb_all = self.curve_bonds.numpy()
            formed, broken = batch.bonds.world_formed.numpy(), batch.bonds.world_broken.numpy()
        outs = []
        for k, w in enumerate(worlds):
            n_s = int(si[k, 2])
            strain = cv[k, :n_s, 0].astype(float)
            stress = cv[k, :n_s, 1].astype(float)
            if status[k] != 1 and n_s == 0:
                outs.append({"status": "failed", "error": reasons[k], "metrics": {"steps": int(steps[k])}})
                continue
            # a world that failed while loading keeps its curve to the failure: the step it
            # fails in records no sample (the freeze comes before the scenario's update)
            m = curve_metrics(strain, stress)
            p = w.params
            h0 = float(sf[k, 0])
            if status[k] != 1:
                m.update(partial_curve_metrics(strain))
                # its walls froze with it: the platen tells the strain of the failure itself
                tw = int(self.cfg_i[k, 7])
                if p["loading"] == "shear":
                    m["failed_at_strain"] = float(wall_p0[tw, 0] - wall_a0[tw, 0]) / h0
                else:
                    m["failed_at_strain"] = (h0 - float(wall_p0[tw, 1] - w.cfg_f[3])) / h0
            # inertial number I = ε̇ d sqrt(ρ/p), p the platen's normal stress (in shear the
            # curve is τ, so its last normal stress) and at least the seating stress (by
            # default the specimen's mean gravity stress)
            normal = np.full_like(stress, float(sf[k, 8])) if p["loading"] == "shear" else np.abs(stress)
            pressure = np.maximum(normal, max(float(sf[k, 5]), 1e-12))
            speed = float(sf[k, 7])
            rate = speed / h0
            inertial = rate * 2 * float(w.cfg_f[12]) * np.sqrt(p["density"] / pressure)
            s0 = batch.np_world_particle_start[k]
            kept = int(active[s0 : s0 + batch.np_world_particle_count[k]].sum())
            m.update(
                {
                    "porosity_reached": float(sf[k, 1]),
                    "coordination": float(sf[k, 2]),
                    "floater_fraction": float(sf[k, 3]),
                    "settle_unbalanced_ratio": float(sf[k, 4]),
                    "seating_stress_Pa": float(sf[k, 5]),
                    "seating_strain": float(sf[k, 6]),
                    "height_m": h0,
                    "particle_count": kept,
                    "particles_trimmed": int(w.spec.n) - kept,
                    "dt_s": float(w.cfg_f[14]),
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
                m["normal_stress_Pa"] = float(sf[k, 8])
            if p["packing"]:
                # how far the re-settle of a packing from CSV got: the unbalanced force over the
                # weight at its end, and whether its step cap ended it before settle_tolerance
                m["resettle_unbalanced"] = float(sf[k, 4])
                m["resettle_capped"] = bool(sf[k, 4] >= p["settle_tolerance"])
                m["resettle_steps"] = int(si[k, 5])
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
        w.cfg_i[15] = 1
    cb = CompressionBatch(worlds, device)
    cb.run_genesis(cb.max_steps, 200 if device == "cpu" else 1000)
    status = cb.batch.world_status.numpy()
    reasons = cb.sim.failure_reasons()
    x = cb.batch.particle_x.numpy()
    r = cb.batch.particle_radius.numpy()
    active = cb.batch.particle_active.numpy()
    out = []
    for k, c in enumerate(cases):
        if status[k] not in (0, 1):
            raise RuntimeError(f"genesis of case {c.id} failed: {reasons[k]}")
        s0, n = cb.batch.np_world_particle_start[k], cb.batch.np_world_particle_count[k]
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
