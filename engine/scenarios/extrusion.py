"""Scenario ``extrusion``: contact forces in a syringe during extrusion bioprinting (SPEC §8, seed ch. 5).

A 2D syringe of wall segments (``engine/geometry.py``): barrel, converging nozzle,
needle of inner diameter d and length L, a substrate at the stand-off below the needle
exit and a piston. Genesis fills the barrel with discs (r = 10 µm by default, seed
erratum 9) whose radii grow without friction or gravity, then settle under gravity
with μ = 0 while a temporary wall closes the needle exit, so the cone and the needle
fill as in a primed syringe. Then the Table 4 parameters are switched on, the outlet
wall is removed, the piston is placed just above the material and moves down at
``piston_speed``. Material that leaves the domain (rolls off the substrate) is removed
and counted as lost.

Outputs per world, all gathered on the device and read once at the end:
mean contact force per monitoring region (entry, center, exit, substrate) as a time
series and averaged over the steady window (the last ``steady_fraction`` of the
piston's travel), the force-chain component ratio μ_c per region (seed eq 5.1), the
piston force, the masses in barrel, needle, flight, deposit and lost versus time, and
a time-averaged binned contact-force field for contour plots.

The ink. Without cohesion the Table 4 material (μ = 0.001) drains through the needle
under gravity like an hourglass (at the seed's 1 mm/s the piston sweeps ρ·t·φ·B·v ≈ 0.9 g/s
per metre of thickness while a 200 µm needle drains ~1.4-3 g/s): ``gravity_drained``. A
bioink is a yield-stress material that stays in the syringe until it is pushed, so the
default ink is cohesive: contact adhesion ``adhesion`` σ_a = 150 Pa (touching grains pull
with σ_a·2R_r·t, model extension of engine/contact.py). Why adhesion and not the other
cohesion laws, with these discs of PFC2D's unit thickness t = 1 m: the pull over a grain's
weight (the granular Bond number) is

- adhesion: Bo = σ_a r t/(ρ π r² t g) = σ_a/(ρ π r g): 427 at r = 10 µm, 213 at 20 µm,
  independent of the thickness, as a continuum yield stress is;
- van der Waals (``vdw_law=cutoff``, A = 1e-19 J, z0 = 0.5 nm): A r/(12 z0²)/(ρ π r² t g)
  = 0.09 at r = 10 µm: a 1 m thick disc outweighs its pull (docs/van-der-waals.md);
- capillary bridges: ~2πγR_eq/(ρ π r² t g) ≈ 0.6 at 10 µm.

Measured on the CPU syringe of tests/engine/test_extrusion_ink.py (one fall time at rest,
seed 1): dry 16 %, ``vdw_law=cutoff`` 15 %, ``capillary`` (ω_c = 0.05) 14 %, adhesion
10 Pa 11 %, 30-150 Pa under 1 % of the ink extruded; docs/extrusion.md has the numbers.
Why 150 Pa: in the seed's grid (r = 10 µm, 1 mm/s, 3 packings) 100 Pa held the 0.25 and
0.5 mm needles but 7 of the 9 plugs of 1 mm needles of 300-500 µm crept out at 4-23 % per
fall time; 150 Pa holds all 36 worlds (at most 0.03 % dripped, no creep) and every one
flows under the piston. At r = 20 µm the linear contacts of a 200 µm needle then reach the
overlap limit at a 10 mm/s push (piston pressure ~230 Pa) but not at 5 mm/s.

Protocol around it: the syringe is filled dry (so the cone and the needle fill), then the
adhesion comes on with the outlet still closed for ``BOND_STEPS`` genesis steps (switched
on at the opening, its sudden pull shakes a few grains out of the tip); the outlet wall is
then lowered by ``RELEASE_DEPTH`` mean diameters over ``release_falls`` fall times
sqrt(2H/g) of the syringe height and removed, as a cap comes off: the plug's weight, which
the wall carried, passes to the ink's tension quasi-statically. Pulled away at once, it
left the plug in near free fall (needle grains at 5-8 mm/s after 2 ms), its contacts
opened and 1 mm plugs dripped 3-17 % (issue #33; docs/extrusion.md). Then the piston is
held still just above the material for ``rest_falls`` fall times. The ink holds when less
than ``HOLD_LIMIT`` (1 %) of it has dripped (``dripped_fraction_at_rest``: grains below the
tip that touch nothing or are nearer the substrate than the tip) and the mass below the tip
grows by less than 1 % per fall time over the rest's second half
(``creep_fraction_per_fall``). A meniscus that hangs from the tip by the plug's contacts is
below the tip (``extruded_fraction_at_rest``, ``hanging_fraction_at_rest``) but holds: in a
400-500 µm needle one sagging grain row is ~2 % of the ink. Then the piston pushes
at ``piston_speed``. The piston force, low-passed over a sample interval, may not exceed
``max_piston_pressure`` × B × t: the piston stops there. ``ink_regime`` and
``ink_message`` say per world whether the ink held and flowed (``extrudes``), drained at
rest (``drains_at_rest``: cohesion too weak), did not flow within the pressure limit
(``blocked``: too strong) or was cut short by it (``pressure_limited``). Contact forces
(particle-particle only; wall contacts are left out of the region means) include the
adhesion's pull.

Defaults the seed does not give (particles of r = 10 µm, d = 20 µm):

- ``barrel_width`` 1 mm: 50 diameters, twice the widest needle swept (500 µm), so
  every needle is a real contraction and the barrel holds ~2000 discs at 1 mm fill;
- ``cone_angle`` 45° half-angle (a 90° included cone, as in common Luer tips): the cone
  is then (B - d)/2 tall, 250-400 µm, comparable to the needles;
- ``fill_height`` 1 mm: material for 0.3 mm of piston travel plus a 0.7 mm reservoir,
  so the steady window is not starved;
- ``standoff`` 0.3 mm: between 0.6 and 1.5 needle diameters, the usual printing
  range (stand-off ≈ nozzle diameter), and 15 particle diameters, so the substrate
  band and the exit band never overlap;
- ``substrate_width`` 2 mm: twice the barrel, room for the deposited heap.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from ..contact import particle_mass
from ..genesis import check_fill, implied_particles, jittered_positions, particle_count, random_radii
from ..geometry import REGIONS, Syringe
from ..kernels.genesis import GenesisConfig, genesis_config, genesis_phase, start_test_law
from ..kernels.views import MaterialArrays, ParticleArrays, PhaseArrays, WallArrays, scenario_views
from ..model import WorldSpec
from ..params import Param, cohesion_from, cohesion_params, material_from, material_params
from ..solver import restart_wall_at_height
from ..structs import global_walls, struct_array
from .base import Case, Scenario, require
from .common import run_batch, run_sampled_batch, time_steps, with_overrides

wp.set_module_options({"enable_backward": False})  # no gradients are taken: skip compiling the adjoint kernels

GROW, SETTLE, BOND, REST, EXTRUDE = 0, 1, 2, 3, 4
GENESIS_DAMPING = 0.7  # strong local damping while the syringe is filled: only its end state matters
PISTON_GAP = 0.25  # the piston starts this many mean radii above the highest particle [-]
FIELD_BIN_DIAMETERS = 2.0  # contour field bin size in mean diameters [-]
FIELD_MAX_BINS = 160  # per axis
DENSE_2D = 0.82  # random dense packing fraction of 2D discs [-]
BOND_STEPS = 2000  # genesis steps with adhesion on and the outlet closed, before it opens [-]
HOLD_LIMIT = 0.01  # dripped fraction, and creep per fall time, at rest above which the ink drains [-]
RELEASE_FALLS = 1.0  # default outlet release in fall times [-] (~2 mm/s), see the module docstring
RELEASE_DEPTH = 1.0  # the outlet wall is lowered this many mean diameters while it is released [-]
MAX_PISTON_PRESSURE = 1000.0  # default piston pressure limit [Pa], see the module docstring
MAX_CELLS = 4_000_000  # cell-grid size of one world, so a mistyped length fails fast
SERIES_COLUMNS = (
    "time_s",
    "piston_y_m",
    "piston_force_N",
    "barrel_mass_kg",
    "needle_mass_kg",
    "in_flight_mass_kg",
    "deposited_mass_kg",
    "lost_mass_kg",
)

INK_ADHESION = 150.0  # default contact adhesion of the ink [Pa], see the module docstring

PARAMS = (
    with_overrides(material_params(), adhesion=INK_ADHESION)
    + cohesion_params()
    + (
        Param("radius", 10e-6, "m", "mean particle radius (seed §5.2: 10 µm)", float, low=0.0, low_open=True),
        Param("radius_spread", 0.2, "-", "radii uniform in [r(1-s), r(1+s)]", float, low=0.0, high=0.9),
        Param(
            "porosity",
            0.25,
            "-",
            "target porosity of the generation box, for N = 4A(1-n)/(π<d²>) (seed §3.2)",
            float,
            low=0.05,
            high=0.9,
        ),
        Param(
            "particles",
            0,
            "-",
            "number of particles; 0 = from porosity and the generation box",
            int,
            low=0,
            high=500000,
        ),
        Param("nozzle_diameter", 200e-6, "m", "needle inner diameter d", float, low=0.0, low_open=True),
        Param("needle_length", 0.25e-3, "m", "needle length L", float, low=0.0, low_open=True),
        Param(
            "barrel_width",
            1.0e-3,
            "m",
            "barrel inner width B (seed gives none: 2× the widest needle swept)",
            float,
            low=0.0,
            low_open=True,
        ),
        Param(
            "cone_angle", 45.0, "deg", "nozzle half-angle between cone wall and needle axis", float, low=5.0, high=85.0
        ),
        Param(
            "fill_height",
            1.0e-3,
            "m",
            "height of the barrel box filled with particles at genesis",
            float,
            low=0.0,
            low_open=True,
        ),
        Param("standoff", 0.3e-3, "m", "gap between needle exit and substrate", float, low=0.0, low_open=True),
        Param(
            "substrate_width",
            2.0e-3,
            "m",
            "substrate width; material rolling off its ends is lost",
            float,
            low=0.0,
            low_open=True,
        ),
        Param("piston_speed", 1e-3, "m/s", "piston speed (seed: 1 mm/s)", float, low=0.0, low_open=True),
        Param(
            "piston_travel",
            0.3e-3,
            "m",
            "piston travel after the outlet opens; duration = travel/speed",
            float,
            low=0.0,
            low_open=True,
        ),
        Param(
            "rest_falls",
            1.0,
            "-",
            "rest with the outlet open and the piston still before it pushes, in fall times sqrt(2H/g) of the syringe height H; 0 = push at once",
            float,
            low=0.0,
            high=20.0,
        ),
        Param(
            "release_falls",
            RELEASE_FALLS,
            "-",
            "time over which the outlet wall is lowered by one mean diameter before it is removed and the rest begins, in fall times sqrt(2H/g) (the plug's weight passes to the ink quasi-statically); 0 = removed at once",
            float,
            low=0.0,
            high=5.0,
        ),
        Param(
            "max_piston_pressure",
            MAX_PISTON_PRESSURE,
            "Pa",
            "largest piston pressure the scenario applies (force over barrel width × thickness, low-passed over a sample interval); above it the piston stops and the ink is reported blocked",
            float,
            low=0.0,
            low_open=True,
        ),
        Param("sample_interval", 1e-3, "s", "time between samples of forces and masses", float, low=0.0, low_open=True),
        Param(
            "steady_fraction",
            0.5,
            "-",
            "last fraction of the travel averaged for the steady-state metrics",
            float,
            low=0.0,
            high=1.0,
            low_open=True,
        ),
        Param(
            "settle_tolerance",
            1e-2,
            "-",
            "mean unbalanced force / mean weight that ends settling (the fill is disturbed at once by the opening: no strict equilibrium needed)",
            float,
            low=0.0,
            low_open=True,
        ),
        Param(
            "domain_height",
            0.0,
            "m",
            "largest allowed height substrate→barrel top; 0 = as the geometry needs",
            float,
            low=0.0,
        ),
    )
)


def syringe_from(p: dict) -> Syringe:
    return Syringe.from_params(p)


inventory7 = wp.types.vector(length=7, dtype=float)


@wp.func
def syringe_part(x: float, y: float, r_needle: float, y_needle_top: float, r_barrel: float, y_barrel_bottom: float):
    """Where a centre lies: 2 inside the cone or barrel, 1 inside the needle's bore, 0 outside (extruded).

    Inside means within the wall line, |x| <= the syringe's half-width at y (Syringe.half_width):
    a cohesive deposit piles up beside the needle's tip, above y = 0 but outside the bore.
    """
    part = int(0)
    if y >= 0.0:
        hw = r_needle
        if y > y_needle_top:
            hw = wp.min(
                r_barrel,
                r_needle + (y - y_needle_top) * (r_barrel - r_needle) / wp.max(y_barrel_bottom - y_needle_top, 1e-30),
            )
        if wp.abs(x) <= hw:
            part = 1
            if y > y_needle_top:
                part = 2
    return part


@wp.func
def world_inventory(
    start: int,
    count: int,
    r_needle: float,
    y_needle_top: float,
    r_barrel: float,
    y_barrel_bottom: float,
    y_drip: float,
    particle_active: wp.array(dtype=int),
    particle_x: wp.array(dtype=wp.vec2),
    particle_radius: wp.array(dtype=float),
    particle_radius0: wp.array(dtype=float),
    particle_growth: wp.array(dtype=float),
    particle_ncontact: wp.array(dtype=int),
    rho: float,
    th: float,
    mm: int,
):
    """(material top [m], barrel mass, needle mass, extruded mass, active mass [kg], mean coordination [-],
    dripped mass [kg]).

    Extruded: every particle out of the syringe (syringe_part) or removed from the domain. Dripped:
    the extruded particles that have left the plug: removed, touching nothing (falling), or below
    ``y_drip`` (nearer the substrate than the tip). A hanging meniscus, grains below the tip held
    by the plug's contacts, is extruded but has not dripped. A serial pass in the world's thread,
    run three times per world (outlet opening, middle and end of the rest).
    """
    top = float(-1e30)
    barrel = float(0.0)
    needle = float(0.0)
    out = float(0.0)
    dripped = float(0.0)
    active = float(0.0)
    nc = int(0)
    na = int(0)
    for k in range(count):
        i = start + k
        m = particle_mass(particle_radius0[i] * particle_growth[i], rho, th, mm)
        xi = particle_x[i]
        if particle_active[i] != 0:
            top = wp.max(top, xi[1] + particle_radius[i])
            active += m
            nc += particle_ncontact[i]
            na += 1
            part = syringe_part(xi[0], xi[1], r_needle, y_needle_top, r_barrel, y_barrel_bottom)
            if part == 2:
                barrel += m
            elif part == 1:
                needle += m
            else:
                out += m
                if particle_ncontact[i] == 0 or xi[1] < y_drip:
                    dripped += m
        else:
            out += m
            dripped += m
    return inventory7(top, barrel, needle, out, active, float(nc) / float(wp.max(na, 1)), dripped)


@wp.struct
class ExtrusionConfig:
    """Model: one extrusion world's syringe and stroke, fixed for the run (SI units; steps are counts)."""

    genesis: GenesisConfig
    sample_every: int  # steps between samples while the piston pushes
    samples: int  # samples at most
    piston_wall: int  # the piston's wall index (global in the batch)
    outlet_wall: int  # the closed outlet's, removed when it opens
    extrude_steps: int  # steps the piston pushes at most
    rest_steps: int  # steps the piston rests after the outlet is removed
    release_steps: int  # steps the outlet wall is lowered before it is removed (0: removed at once)
    release_speed: float  # the outlet wall's downward speed while it is lowered [m/s]
    bond_steps: int  # steps with the ink's cohesion on and the outlet still closed
    piston_speed: float  # [m/s]
    piston_gap: float  # the piston starts this far above the highest particle [m]
    y_needle_top: float  # [m]
    y_barrel_bottom: float  # [m]
    y_drip: float  # below this height an extruded grain has left the plug (half the stand-off) [m]
    max_radius: float  # largest particle radius [m]
    max_piston_force: float  # the low-passed piston force that stops the push [N]
    force_filter: float  # weight of a step in the piston force's low-pass [-]
    needle_half_width: float  # [m]
    barrel_half_width: float  # [m]


@wp.struct
class ExtrusionProgress:
    """State: one extrusion world's phase and what it recorded (SI units)."""

    phase: int  # GROW, SETTLE, BOND, REST, EXTRUDE
    phase_step: int  # steps in the phase so far
    sample: int  # samples taken
    bottomed: int  # 1: the piston reached the nozzle
    pressure_limited: int  # 1: the piston force reached max_piston_force
    push_start: float  # time the push began [s]
    mass: float  # ink mass when the outlet opened [kg]
    unbalanced: float  # mean unbalanced force / mean weight at the end of settling [-]
    coordination: float  # contacts per particle when the outlet opened [-]
    material_top: float  # the ink's top when the outlet opened [m]
    rest_barrel_mass: float  # ink in the barrel at the end of the rest [kg]
    rest_needle_mass: float  # in the needle [kg]
    rest_extruded_mass: float  # out of it [kg]
    rest_dripped_mass: float  # out of it and off the plug (world_inventory) [kg]
    rest_mid_extruded_mass: float  # out of it half-way through the rest [kg]
    outlet_force_open: float  # downward force of the ink on the outlet wall when it began to open [N]
    outlet_force_removed: float  # the same when it was removed [N]
    piston_force: float  # the piston force, low-passed over a sample interval [N]


@wp.kernel
def update_extrusion_worlds(
    parts: ParticleArrays,
    mat: MaterialArrays,
    ctl: PhaseArrays,
    walls: WallArrays,
    world_time: wp.array(dtype=wp.float64),
    cfg: wp.array(dtype=ExtrusionConfig),
    # outputs
    world_status: wp.array(dtype=int),
    world_sample_slot: wp.array(dtype=int),
    progress: wp.array(dtype=ExtrusionProgress),
    series: wp.array3d(dtype=float),
):
    w = wp.tid()
    world_sample_slot[w] = -1
    if world_status[w] != 0:
        return
    c = cfg[w]
    st = progress[w]  # a copy: written back at the end
    phase = st.phase
    ps = st.phase_step + 1
    st.phase_step = ps
    start = parts.start[w]
    count = parts.count[w]
    rho = mat.density[w]
    th = mat.thickness[w]
    mm = mat.mass_model[w]
    pw = c.piston_wall

    if phase < BOND:
        gen = genesis_phase(w, phase, ps, c.genesis, parts, mat, ctl)
        if gen[1] >= 0.0:
            st.unbalanced = gen[1]
        if phase == 0 and gen[0] > 0.0:
            st.phase = 1
            st.phase_step = 0
        if phase == 1 and gen[0] > 0.0:
            # settled dry, so the cone and the needle are full: the ink's adhesion (and any
            # other contact extension) comes on with the outlet still closed, and genesis's
            # damping absorbs the jolt of the sudden pull before the outlet opens
            ctl.ext_on[w] = 1
            st.phase = BOND
            st.phase_step = 0
    elif phase == BOND or phase == REST:
        # the end of the bond (the outlet opens) or of the rest (the piston starts): both take
        # one inventory of the world and put the piston just above the material
        opening = phase == BOND
        last = c.release_steps + c.rest_steps
        if opening:
            last = c.bond_steps
        if phase == REST and ps == c.release_steps:
            # lowered clear of a plug that hangs by its own tension: the wall goes
            ow = c.outlet_wall
            st.outlet_force_removed = -walls.f[ow][1]
            walls.active[ow] = 0
            restart_wall_at_height(ow, walls.p0[ow][1], world_time[w], wp.vec2(0.0, 0.0), walls)  # and stops there
        # half-way through the rest a first count of what is below the tip: a meniscus that
        # hangs has stopped growing by then, a slow flow has not (ink_metrics' creep)
        mid = phase == REST and c.rest_steps > 1 and ps == c.release_steps + c.rest_steps // 2
        inv = inventory7()
        if mid or ps >= last:
            inv = world_inventory(
                start,
                count,
                c.needle_half_width,
                c.y_needle_top,
                c.barrel_half_width,
                c.y_barrel_bottom,
                c.y_drip,
                parts.active,
                parts.x,
                parts.radius,
                parts.radius0,
                parts.growth,
                parts.ncontact,
                rho,
                th,
                mm,
            )
            if mid:
                st.rest_mid_extruded_mass = inv[3]
        if ps >= last:
            y_piston = inv[0]
            v_piston = float(0.0)
            if opening:
                # syringe filled: Table 4 parameters and cohesion on, outlet open, the piston
                # held still for the rest
                ow = c.outlet_wall
                st.outlet_force_open = -walls.f[ow][1]
                if c.release_steps > 0:
                    # lowered slowly, as a cap comes off: the plug's weight passes from the wall
                    # to the ink's tension quasi-statically. Pulled away at once, the wall leaves
                    # the plug in near free fall (it reaches 5-8 mm/s in 2 ms) and its contacts open
                    restart_wall_at_height(ow, walls.p0[ow][1], world_time[w], wp.vec2(0.0, -c.release_speed), walls)
                else:
                    st.outlet_force_removed = st.outlet_force_open
                    walls.active[ow] = 0
                start_test_law(w, c.genesis, mat, ctl)
                st.mass = inv[4]
                st.coordination = inv[5]
                st.material_top = inv[0]
                st.phase = REST
            else:
                # the rest is over: record what held, then push (from no lower than the cone)
                st.rest_barrel_mass = inv[1]
                st.rest_needle_mass = inv[2]
                st.rest_extruded_mass = inv[3]
                st.rest_dripped_mass = inv[6]
                y_piston = wp.max(inv[0], c.y_barrel_bottom)
                v_piston = -c.piston_speed
                st.push_start = float(world_time[w])
                st.phase = EXTRUDE
            restart_wall_at_height(pw, y_piston + c.piston_gap, world_time[w], wp.vec2(0.0, v_piston), walls)
            st.phase_step = 0
    else:
        k = st.sample
        if (ps - 1) % c.sample_every == 0 and k < c.samples:
            # the masses of this sample are summed over the particles by accumulate_sample_masses
            series[w, k, 0] = float(world_time[w]) - st.push_start
            series[w, k, 1] = walls.p0[pw][1]
            series[w, k, 2] = walls.f[pw][1]
            world_sample_slot[w] = k
            st.sample = k + 1
        # piston force low-passed over a sample interval: the limit is on the pushing load,
        # not on the contact impacts of single grains
        ff = st.piston_force + c.force_filter * (walls.f[pw][1] - st.piston_force)
        st.piston_force = ff
        if ff > c.max_piston_force:
            st.pressure_limited = 1  # the ink resists the largest piston force allowed: stop pushing
            world_status[w] = 1
        if wp.min(walls.p0[pw][1], walls.p1[pw][1]) < c.y_barrel_bottom + 2.0 * c.max_radius:
            st.bottomed = 1  # the piston reached the nozzle: stop before it crushes the cone's material
            world_status[w] = 1
        if ps >= c.extrude_steps:
            world_status[w] = 1
    progress[w] = st


@wp.kernel
def accumulate_sample_masses(
    particle_world: wp.array(dtype=int),
    particle_active: wp.array(dtype=int),
    particle_x: wp.array(dtype=wp.vec2),
    particle_radius0: wp.array(dtype=float),
    particle_growth: wp.array(dtype=float),
    particle_ncontact: wp.array(dtype=int),
    world_density: wp.array(dtype=float),
    world_thickness: wp.array(dtype=float),
    world_mass_model: wp.array(dtype=int),
    world_sample_slot: wp.array(dtype=int),
    cfg: wp.array(dtype=ExtrusionConfig),
    # outputs
    series: wp.array3d(dtype=float),
):
    # one thread per particle, not a loop in the world's one thread: a serial pass over a
    # world's thousands of particles stalls the whole batch's step on a GPU. Float atomics,
    # as in eval_contact_stats: these sums are outputs, never fed back into the dynamics.
    i = wp.tid()
    w = particle_world[i]
    k = world_sample_slot[w]
    if k < 0:
        return
    m = particle_mass(
        particle_radius0[i] * particle_growth[i], world_density[w], world_thickness[w], world_mass_model[w]
    )
    xi = particle_x[i]
    col = 7  # lost: left the domain
    if particle_active[i] != 0:
        c = cfg[w]
        part = syringe_part(xi[0], xi[1], c.needle_half_width, c.y_needle_top, c.barrel_half_width, c.y_barrel_bottom)
        if part == 2:
            col = 3  # barrel
        elif part == 1:
            col = 4  # needle
        elif particle_ncontact[i] == 0:
            col = 5  # in flight
        else:
            col = 6  # deposited
    wp.atomic_add(series, w, k, col, m)


def ink_metrics(p: dict, sy: Syringe, cfg: dict, st, extruded_end: float) -> dict:
    """Whether the ink held at rest and flowed under the piston, from one world's end state.

    ``cfg``: the world's ExtrusionConfig row; ``st``: its ExtrusionProgress (a record of
    ``progress.numpy()``); ``extruded_end``: extruded mass at the last sample [kg]. The flags
    are regime checks, not failures: a case whose ink drains at rest or does not flow within
    ``max_piston_pressure`` says so in ``ink_regime`` and ``ink_message`` instead of passing
    for an extrusion result.
    """
    mass0 = float(st["mass"])
    rest_steps = int(cfg["rest_steps"])
    release_steps = int(cfg["release_steps"])
    dt = float(cfg["genesis"]["dt_test"])
    barrel, needle, out, dripped = (
        float(st[f]) for f in ("rest_barrel_mass", "rest_needle_mass", "rest_extruded_mass", "rest_dripped_mass")
    )
    frac = out / mass0 if mass0 > 0 else float("nan")
    # the hold is judged on what left the plug: grains of a meniscus that hangs from the tip by
    # the plug's own contacts are below the tip (extruded) but have not dripped
    drip = dripped / mass0 if mass0 > 0 else float("nan")
    # and on what still flows out at its end: the growth of the mass below the tip over the
    # rest's second half, per fall time of the syringe, as a fraction of the ink
    fall = sy.fall_time(p["gravity"]) if p["gravity"] > 0 else float("nan")
    half = (rest_steps - rest_steps // 2) * dt
    creep = (out - float(st["rest_mid_extruded_mass"])) / mass0 * fall / half if rest_steps > 1 and mass0 > 0 else 0.0
    limited = bool(st["pressure_limited"])
    pushed_out = extruded_end - out  # extruded while the piston pushed [kg]
    rested = rest_steps > 0
    drains = rested and not (drip < HOLD_LIMIT and creep < HOLD_LIMIT)
    blocked = limited and pushed_out < HOLD_LIMIT * mass0
    if drains:
        regime = "drains_at_rest"
        msg = (
            f"the ink drains at rest: {100 * drip:.3g} % dripped from the needle in {release_steps * dt:.3g} s of the outlet's "
            f"release and {rest_steps * dt:.3g} s with the piston still, and it still flowed out at "
            f"{100 * creep:.3g} % per fall time at the end (limit {100 * HOLD_LIMIT:g} % for each); its cohesion is too "
            "weak for this needle: raise adhesion"
        )
    elif blocked:
        regime = "blocked"
        msg = (
            f"the ink does not flow: the piston reached max_piston_pressure ({p['max_piston_pressure']:g} Pa) with "
            f"{100 * pushed_out / mass0:.3g} % of the ink extruded; its cohesion is too strong for this needle: lower adhesion"
        )
    elif limited:
        regime = "pressure_limited"
        msg = (
            f"the piston stopped at max_piston_pressure ({p['max_piston_pressure']:g} Pa) after extruding "
            f"{100 * pushed_out / mass0:.3g} % of the ink: the steady window is cut short"
        )
    else:
        regime = "extrudes" if rested else "extrudes_untested_at_rest"
        msg = (
            f"holds at rest ({100 * drip:.3g} % dripped, {100 * (frac - drip):.3g} % hanging from the tip with the "
            "piston still) and flows under the piston"
            if rested
            else "flows under the piston; rest_falls = 0, so holding at rest was not tested"
        )
    return {
        "fall_time_s": fall,
        "rest_time_s": rest_steps * dt,
        "release_time_s": release_steps * dt,
        # the ink's load on the outlet wall as it began to open and as it was removed: a plug
        # that hangs by its own tension has left the lowered wall (0 N)
        "outlet_force_open_N": float(st["outlet_force_open"]),
        "outlet_force_removed_N": float(st["outlet_force_removed"]),
        "barrel_mass_at_rest_kg": barrel,
        "needle_mass_at_rest_kg": needle,
        "extruded_mass_at_rest_kg": out,
        "extruded_fraction_at_rest": frac if rested else float("nan"),
        "dripped_mass_at_rest_kg": dripped,
        "dripped_fraction_at_rest": drip if rested else float("nan"),
        "hanging_fraction_at_rest": frac - drip if rested else float("nan"),
        "creep_fraction_per_fall": creep if rested else float("nan"),
        "rest_mass_balance_error": abs(barrel + needle + out - mass0) / mass0 if mass0 > 0 else float("nan"),
        "ink_holds_at_rest": (not drains) if rested else None,
        "ink_blocked": blocked,
        "piston_pressure_limited": limited,
        "ink_regime": regime,
        "ink_message": msg,
    }


class _World:
    """Host-side description of one extrusion world.

    ``cfg``: its ExtrusionConfig as field name → value (float64 host values, wall indices the
    world's own), for the device (struct_array) and for the metrics.
    """

    def __init__(self, spec, cfg, params, case, syringe, field):
        self.spec, self.cfg, self.params, self.case = spec, cfg, params, case
        self.syringe, self.field = syringe, field


def _build(case: Case) -> _World:
    p = case.params
    mat = material_from(p)
    sy = syringe_from(p)
    rng = np.random.default_rng(case.seed)
    r, s = p["radius"], p["radius_spread"]
    lo, hi = sy.fill_box()
    n = p["particles"] or particle_count((hi[0] - lo[0]) * (hi[1] - lo[1]), p["porosity"], r, s)
    radii = random_radii(rng, n, r, s)
    x, s0 = jittered_positions(rng, radii, lo, hi)
    rmin, rmax = float(radii.min()), float(radii.max())
    dt_gen, dt = time_steps(p["timestep_factor"], mat, rmin, rmax)
    grow, relax, check = 2000, 1000, 100
    g = max(mat.gravity, 1e-12)
    # a falling disc under local damping α accelerates at (1-α)·g: settling lasts at least the
    # time to fall from the fill top to the closed outlet at that rate
    fall = math.sqrt(2.0 * sy.y_fill_top / ((1.0 - GENESIS_DAMPING) * g))
    min_settle = int(fall / dt_gen) if mat.gravity > 0 else check
    max_settle = max(5 * min_settle, 20000)
    extrude_steps = int(math.ceil(p["piston_travel"] / p["piston_speed"] / dt))
    rest = p["rest_falls"] * sy.fall_time(mat.gravity) if mat.gravity > 0 else 0.0
    rest_steps = int(math.ceil(rest / dt))
    release = p["release_falls"] * sy.fall_time(mat.gravity) if mat.gravity > 0 else 0.0
    release_steps = int(math.ceil(release / dt))
    every = max(1, int(round(p["sample_interval"] / dt)))
    samples = extrude_steps // every + 2
    walls = sy.walls()
    coh = cohesion_from(p, p["porosity"])
    cfg = {
        "genesis": genesis_config(
            grow, relax, check, min_settle, max_settle, s0, p["settle_tolerance"], GENESIS_DAMPING, dt, coh
        ),
        "sample_every": every,
        "samples": samples,
        "piston_wall": sy.wall_index("piston"),
        "outlet_wall": sy.wall_index("outlet"),
        "extrude_steps": extrude_steps,
        "rest_steps": rest_steps,
        "release_steps": release_steps,
        "release_speed": RELEASE_DEPTH * 2.0 * r / (release_steps * dt) if release_steps else 0.0,
        "bond_steps": BOND_STEPS,
        "piston_speed": p["piston_speed"],
        "piston_gap": PISTON_GAP * r,
        "y_needle_top": sy.y_needle_top,
        "y_barrel_bottom": sy.y_barrel_bottom,
        "y_drip": 0.5 * sy.y_substrate,
        "max_radius": rmax,
        "max_piston_force": p["max_piston_pressure"] * p["barrel_width"] * p["thickness"],
        "force_filter": min(1.0, dt / p["sample_interval"]),
        "needle_half_width": 0.5 * p["nozzle_diameter"],
        "barrel_half_width": 0.5 * p["barrel_width"],
    }
    spec = WorldSpec(
        mat, x, radii, lo=sy.lo(), hi=sy.hi(), dt=dt_gen, walls=walls, radius_scale=s0, escape_remove=True, cohesion=coh
    )
    (fx0, fy0), (fx1, fy1) = sy.field_box()
    bin_ = FIELD_BIN_DIAMETERS * 2.0 * r
    field = (
        (fx0, fy0),
        (fx1, fy1),
        (
            min(FIELD_MAX_BINS, max(1, int(round((fx1 - fx0) / bin_)))),
            min(FIELD_MAX_BINS, max(1, int(round((fy1 - fy0) / bin_)))),
        ),
    )
    spec.max_steps = grow + relax + max_settle + BOND_STEPS + release_steps + rest_steps + extrude_steps + 1000
    return _World(spec, cfg, p, case, sy, field)


class ExtrusionBatch:
    """The device side of an extrusion batch: arrays, the per-world kernel, the sampler, collection."""

    def __init__(self, worlds: list[_World], device: str):
        from ..kernels.sampling import ContactSampler
        from ..model import Batch
        from ..solver import Simulator

        self.worlds = worlds
        self.device = device
        self.batch = batch = Batch([w.spec for w in worlds], device=device)
        W = len(worlds)
        # per-world configuration, wall indices made global in the batch
        self.cfg = global_walls(
            [w.cfg for w in worlds], batch.model.np_world_wall_start, ("piston_wall", "outlet_wall")
        )
        self.config = struct_array(ExtrusionConfig, self.cfg, device)
        self.samples = S = max(c["samples"] for c in self.cfg)
        self.progress = wp.zeros(W, dtype=ExtrusionProgress, device=device)  # per-world progress
        batch.control.world_ext_on.zero_()  # adhesion (and the other contact extensions) act once the syringe is primed
        self.series = wp.zeros((W, S, len(SERIES_COLUMNS)), dtype=float, device=device)
        self.sample_slot = wp.array(np.full(W, -1, np.int32), dtype=int, device=device)
        self.field_from = np.array(
            [int(math.floor((w.cfg["samples"] - 1) * (1.0 - w.params["steady_fraction"]))) for w in worlds],
            dtype=np.int32,
        )
        regions = np.stack([w.syringe.regions() for w in worlds])
        self.sampler = ContactSampler(batch, regions, S, [w.field for w in worlds], self.field_from)
        self.views = scenario_views(batch)  # the update kernel's Model/State/Control arrays
        self.sim = Simulator(batch, self.update)
        self.max_steps = max(w.spec.max_steps for w in worlds)

    def update(self, sim) -> None:
        b = sim.b
        wp.launch(
            update_extrusion_worlds,
            b.world_count,
            inputs=[
                *self.views,
                b.state.world_time,
                self.config,
            ],
            outputs=[
                b.state.world_status,
                self.sample_slot,
                self.progress,
                self.series,
            ],
            device=self.device,
        )
        if b.particle_count:
            wp.launch(
                accumulate_sample_masses,
                b.particle_count,
                inputs=[
                    b.model.particle_world,
                    b.state.particle_active,
                    b.state.particle_x,
                    b.model.particle_radius0,
                    b.control.particle_growth,
                    b.state.particle_ncontact,
                    b.model.world_density,
                    b.model.world_thickness,
                    b.model.world_mass_model,
                    self.sample_slot,
                    self.config,
                ],
                outputs=[self.series],
                device=self.device,
            )
        self.sampler.launch(self.sample_slot)

    def run(self, progress=None) -> float:
        return run_sampled_batch(self, EXTRUDE, "extrusion", progress)

    def collect(self, wall: float) -> list[dict]:
        from ..kernels.sampling import force_chain_ratio

        batch, worlds = self.batch, self.worlds
        status = batch.state.world_status.numpy()
        reasons = self.sim.failure_reasons()
        steps = batch.state.world_step.numpy()
        st = self.progress.numpy()
        ser = self.series.numpy().astype(float)
        rs, fs = self.sampler.read()
        outs = []
        for k, w in enumerate(worlds):
            if status[k] != 1:
                outs.append({"status": "failed", "error": reasons[k], "metrics": {"steps": int(steps[k])}})
                continue
            p, sy = w.params, w.syringe
            n_s = int(st["sample"][k])
            cols = {c: ser[k, :n_s, j] for j, c in enumerate(SERIES_COLUMNS)}
            t = cols["time_s"]
            reg = rs[k, :n_s]  # (samples, R, 4)
            ext = cols["in_flight_mass_kg"] + cols["deposited_mass_kg"] + cols["lost_mass_kg"]
            series = {c: v.tolist() for c, v in cols.items()}
            series["extruded_mass_kg"] = ext.tolist()
            with np.errstate(invalid="ignore", divide="ignore"):
                for j, name in enumerate(REGIONS):
                    series[f"{name}_N"] = (reg[:, j, 0] / reg[:, j, 1]).tolist()
                    series[f"{name}_mu_c"] = force_chain_ratio(reg[:, j, 2], reg[:, j, 3]).tolist()
                    series[f"{name}_contacts"] = reg[:, j, 1].tolist()
            first = int(self.field_from[k])
            win = reg[first:].sum(axis=0)  # (R, 4)
            metrics = {}
            for j, name in enumerate(REGIONS):
                metrics[f"{name}_force_N"] = float(win[j, 0] / win[j, 1]) if win[j, 1] > 0 else float("nan")
                metrics[f"{name}_mu_c"] = float(force_chain_ratio(win[j, 2], win[j, 3]))
                metrics[f"{name}_contacts_mean"] = float(win[j, 1] / max(1, n_s - first))
            fp = cols["piston_force_N"]
            tw = t[first:]
            rate = float(np.polyfit(tw, ext[first:], 1)[0]) if len(tw) >= 3 else float("nan")
            mass0 = float(st["mass"][k])
            top = float(st["material_top"][k])
            solid = mass0 / (p["density"] * p["thickness"]) if p["mass_model"] == "disc" else float("nan")
            phi = solid / sy.interior_area(top)
            expected = p["density"] * p["thickness"] * phi * p["barrel_width"] * p["piston_speed"]
            total = cols["barrel_mass_kg"] + cols["needle_mass_kg"] + ext
            contact = float(np.mean(fp[first:] > 0.0)) if n_s > first else float("nan")
            metrics.update(ink_metrics(p, sy, w.cfg, st[k], float(ext[-1]) if n_s else 0.0))
            metrics.update(
                {
                    "piston_contact_fraction": contact,
                    # the fill drains faster than the piston pushes: the flow is gravity's, not the piston's
                    "gravity_drained": bool(contact < 0.5 or rate > 1.5 * expected),
                    "piston_force_mean_N": float(fp[first:].mean()) if n_s > first else float("nan"),
                    "piston_force_max_N": float(fp.max()) if n_s else float("nan"),
                    "piston_pressure_mean_Pa": float(fp[first:].mean() / (p["barrel_width"] * p["thickness"]))
                    if n_s > first
                    else float("nan"),
                    "initial_mass_kg": mass0,
                    "extruded_mass_kg": float(ext[-1]) if n_s else 0.0,
                    "deposited_mass_kg": float(cols["deposited_mass_kg"][-1]) if n_s else 0.0,
                    "lost_mass_kg": float(cols["lost_mass_kg"][-1]) if n_s else 0.0,
                    "mass_balance_error": float(np.abs(total - mass0).max() / mass0) if n_s else float("nan"),
                    "extrusion_rate_kg_per_s": rate,
                    "continuity_rate_kg_per_s": expected,
                    # bulk ink volume through the needle: the mass rate at the fill's packing fraction
                    "flow_rate_m3_per_s": rate / (p["density"] * phi) if phi > 0 else float("nan"),
                    "piston_flow_rate_m3_per_s": p["barrel_width"] * p["thickness"] * p["piston_speed"],
                    "packing_fraction": phi,
                    "coordination": float(st["coordination"][k]),
                    "settle_unbalanced_ratio": float(st["unbalanced"][k]),
                    "piston_bottomed": bool(st["bottomed"][k]),
                    "steady_from_s": float(t[first]) if n_s > first else float("nan"),
                    "duration_s": float(t[-1]) if n_s else 0.0,
                    "samples": n_s,
                    "particle_count": int(w.spec.n),
                    "dt_s": float(w.cfg["genesis"]["dt_test"]),
                    "genesis_dt_s": float(w.spec.dt),
                    "steps": int(steps[k]),
                    "particle_steps": int(steps[k]) * int(w.spec.n),
                    "wall_time_s": wall,
                }
            )
            nx, ny = (int(v) for v in self.sampler.field_n[k])
            lo = self.sampler.field_lo_np[k]
            bn = self.sampler.field_bin_np[k]
            f = fs[k, : nx * ny].reshape(ny, nx, 2)
            xc = lo[0] + (np.arange(nx) + 0.5) * bn[0]
            yc = lo[1] + (np.arange(ny) + 0.5) * bn[1]
            X, Y = np.meshgrid(xc, yc)
            n_win = max(1, n_s - first)
            with np.errstate(invalid="ignore", divide="ignore"):
                mean = np.where(f[..., 1] > 0, f[..., 0] / np.maximum(f[..., 1], 1), np.nan)
                prof = np.where(
                    f[..., 1].sum(axis=1) > 0, f[..., 0].sum(axis=1) / np.maximum(f[..., 1].sum(axis=1), 1), np.nan
                )
            metrics["field_nx"], metrics["field_ny"] = nx, ny
            field = {
                "x_m": X.ravel().tolist(),
                "y_m": Y.ravel().tolist(),
                "mean_force_N": mean.ravel().tolist(),
                "contacts_per_sample": (f[..., 1] / n_win).ravel().tolist(),
            }
            profile = {
                "y_m": yc.tolist(),
                "mean_force_N": prof.tolist(),
                "contacts_per_sample": (f[..., 1].sum(axis=1) / n_win).tolist(),
            }
            outs.append(
                {
                    "status": "done",
                    "metrics": metrics,
                    "series": {"extrusion": series, "force_field": field, "force_profile": profile},
                }
            )
        return outs


def _simulate(worlds: list[_World], device: str, progress):
    eb = ExtrusionBatch(worlds, device)
    wall = eb.run(progress)
    return eb.collect(wall)


EXTRUSION_COLUMNS = (
    SERIES_COLUMNS[:3]
    + ("extruded_mass_kg",)
    + SERIES_COLUMNS[3:]
    + tuple(f"{r}_N" for r in REGIONS)
    + tuple(f"{r}_mu_c" for r in REGIONS)
    + tuple(f"{r}_contacts" for r in REGIONS)
)


class ExtrusionScenario(Scenario):
    name = "extrusion"
    takes_snapshots = True
    description = "Syringe extrusion (seed ch. 5): contact forces at needle entry, center, exit and substrate; piston force; extruded mass."
    params = PARAMS
    series_columns = {
        "extrusion": EXTRUSION_COLUMNS,
        "force_field": ("x_m", "y_m", "mean_force_N", "contacts_per_sample"),
        "force_profile": ("y_m", "mean_force_N", "contacts_per_sample"),
    }

    def check(self, p):
        r, s = p["radius"], p["radius_spread"]
        dmax = 2.0 * r * (1.0 + s)
        require(
            p["nozzle_diameter"] / dmax >= 3.0,
            "nozzle_diameter",
            f"a needle of {p['nozzle_diameter']:g} m passes fewer than 3 of the largest particles (diameter {dmax:g} m); widen it or use smaller radius",
        )
        require(
            p["barrel_width"] > p["nozzle_diameter"] + dmax,
            "barrel_width",
            f"must exceed nozzle_diameter ({p['nozzle_diameter']:g} m) by a particle diameter; got {p['barrel_width']:g} m",
        )
        require(
            p["needle_length"] >= dmax,
            "needle_length",
            f"must be at least one particle diameter ({dmax:g} m); got {p['needle_length']:g} m",
        )
        require(
            p["fill_height"] >= 4.0 * dmax,
            "fill_height",
            f"must hold at least 4 particle diameters ({4 * dmax:g} m); got {p['fill_height']:g} m",
        )
        require(
            p["standoff"] >= 3.0 * dmax,
            "standoff",
            f"must be at least 3 particle diameters ({3 * dmax:g} m) so material can leave the needle; got {p['standoff']:g} m",
        )
        require(
            p["substrate_width"] > p["nozzle_diameter"],
            "substrate_width",
            f"must be wider than the needle ({p['nozzle_diameter']:g} m); got {p['substrate_width']:g} m",
        )
        require(
            p["piston_travel"] <= 0.6 * p["fill_height"],
            "piston_travel",
            f"must be at most 0.6·fill_height ({0.6 * p['fill_height']:g} m): the settled material is lower than the fill box; got {p['piston_travel']:g} m",
        )
        sy = syringe_from(p)
        (x0, y0), (x1, y1) = sy.fill_box()
        check_fill(p, (x1 - x0) * (y1 - y0), f"{x1 - x0:g} m × {y1 - y0:g} m fill box (barrel_width × fill_height)")
        # the settled fill must fill needle and cone and reach above the piston's stop
        # (2 r_max over the cone top); packed at most at 2D random-dense φ = 0.82
        n = p["particles"] or particle_count(p["barrel_width"] * p["fill_height"], p["porosity"], r, s)
        column = n * math.pi * r * r * (1.0 + s * s / 3.0) / DENSE_2D
        need = sy.interior_area(sy.y_barrel_bottom + dmax)
        require(
            column >= need,
            "fill_height",
            f"{n} particles fill {column:.3g} m² packed, less than the {need:.3g} m² of needle, cone and a piston margin; raise fill_height or particles",
        )
        if p["domain_height"] > 0:
            require(
                sy.height <= p["domain_height"],
                "needle_length",
                f"the syringe (needle {p['needle_length']:g} m + cone {sy.cone_height:g} m + fill {p['fill_height']:g} m + stand-off {p['standoff']:g} m) is {sy.height:g} m tall, more than domain_height {p['domain_height']:g} m",
            )
        lo, hi = sy.lo(), sy.hi()
        cell = 2.2 * dmax
        cells = math.ceil((hi[0] - lo[0]) / cell) * math.ceil((hi[1] - lo[1]) / cell)
        require(
            cells <= MAX_CELLS,
            "radius",
            f"the domain is {cells} cells of {cell:g} m: too fine for its {hi[0] - lo[0]:g} m × {hi[1] - lo[1]:g} m size",
        )
        require(
            p["sample_interval"] < p["piston_travel"] / p["piston_speed"],
            "sample_interval",
            "must be shorter than the extrusion, piston_travel/piston_speed",
        )

    def implied_particles(self, p):
        (x0, y0), (x1, y1) = syringe_from(p).fill_box()
        return implied_particles(p, (x1 - x0) * (y1 - y0))

    def build(self, case):
        return _build(case)

    def run(self, cases, device="cpu", progress=None):
        return run_batch(cases, _build, _simulate, device, progress)

    def write_report(self, results, out, swept):
        from .extrusion_report import write_report

        return write_report(self, results, out, swept)
