"""YADE side of bench/peers.py: a sphere monolayer (z locked) through gelsweep's compression test.

Run by bench/peers.py as ``yade -j1 -n -x bench/peers_yade.py CONFIG.json OUT.json`` (YADE's
own Python; it cannot import gelsweep). With ``make`` in CONFIG it only settles the spheres
(a loose cloud falling under gravity, with friction) and writes them as the packing CSV. CONFIG holds the packing CSV and the test's values in SI
units; OUT gets the curve and the timings. The protocol is gelsweep's for a packing read from a
CSV (engine/scenarios/compression.py), step for step:

1. re-settle under gravity with the run's friction and local damping, for at least
   ``min_settle_steps``, until Σ|F_i + m_i g|/Σ m_i g < ``settle_tolerance`` (checked every
   ``check_steps``) or ``max_settle_steps``;
2. the top platen starts on the highest sphere (max y + r) and moves down at ``platen_speed``;
3. strain counts from the moment the platen stress F_y/(L t) reaches ``seating_stress``
   (H0 = the platen's height then), and the stress is recorded every ``record_steps`` to
   ``max_strain``.

Contacts: one FrictMat, so Ip2_FrictMat_FrictMat_FrictPhys gives k_n = 2E R_a R_b/(R_a+R_b)
(E R against a wall) and k_s = ν k_n; Law2_ScGeom_FrictPhys_CundallStrack is that spring
with an incremental shear spring capped at tan(φ) F_n; NewtonIntegrator's ``damping`` is
Cundall's local damping (gravity included in the damped force, as in gelsweep).
"""

import json
import math
import sys
import time

from yade import O, utils
from yade.wrapper import (
    Bo1_Sphere_Aabb,
    Bo1_Wall_Aabb,
    ForceResetter,
    FrictMat,
    Ig2_Sphere_Sphere_ScGeom,
    Ig2_Wall_Sphere_ScGeom,
    InsertionSortCollider,
    InteractionLoop,
    Ip2_FrictMat_FrictMat_FrictPhys,
    Law2_ScGeom_FrictPhys_CundallStrack,
    NewtonIntegrator,
    PyRunner,
)

cfg = json.load(open(sys.argv[1]))
out_path = sys.argv[2]

g = cfg["gravity"]
L = cfg["width"]
t_stress = cfg["stress_thickness"]
O.materials.append(
    FrictMat(
        young=cfg["modulus"],
        poisson=cfg["shear_over_normal"],
        frictionAngle=math.atan(cfg["friction"]),
        density=cfg["density"],
        label="grain",
    )
)
# FrictPhys takes the smaller of the two friction angles: walls smoother than the grains
O.materials.append(
    FrictMat(
        young=cfg["modulus"],
        poisson=cfg["shear_over_normal"],
        frictionAngle=math.atan(cfg["wall_friction"]),
        density=cfg["density"],
        label="wall",
    )
)
assert cfg["wall_friction"] <= cfg["friction"], "YADE uses min(mu, mu_wall) at a wall"

spheres = []
with open(cfg["packing"]) as f:
    next(f)
    for line in f:
        if line.strip():
            x, y, r = (float(v) for v in line.split(","))
            b = utils.sphere((x, y, 0.0), r, material="grain")
            b.state.blockedDOFs = "zXY"  # a monolayer: in-plane translation, spin about z only
            spheres.append(O.bodies.append(b))
n = len(spheres)
radius = {i: O.bodies[i].shape.radius for i in spheres}
weight = {i: O.bodies[i].state.mass * g for i in spheres}
total_weight = sum(weight.values())
bottom = O.bodies.append(utils.wall((0, 0, 0), axis=1, material="wall"))
left = O.bodies.append(utils.wall((0, 0, 0), axis=0, material="wall"))
right = O.bodies.append(utils.wall((L, 0, 0), axis=0, material="wall"))

O.engines = [
    ForceResetter(),
    InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Wall_Aabb()]),
    InteractionLoop(
        [Ig2_Sphere_Sphere_ScGeom(), Ig2_Wall_Sphere_ScGeom()],
        [Ip2_FrictMat_FrictMat_FrictPhys()],
        [Law2_ScGeom_FrictPhys_CundallStrack()],
    ),
    NewtonIntegrator(gravity=(0, -g, 0), damping=cfg["local_damping"]),
    PyRunner(command="settle_check()", iterPeriod=cfg["check_steps"], label="settler"),
]
O.dt = cfg["dt"]

state = {"ratio": float("nan")}


def unbalanced_ratio():
    """Σ|F_i + m_i g| / Σ m_i g (gelsweep's settle criterion; O.forces holds contact forces only)."""
    s = 0.0
    for i in spheres:
        f = O.forces.f(i)
        s += math.hypot(f[0], f[1] - weight[i])
    return s / total_weight


def settle_check():
    state["ratio"] = unbalanced_ratio()
    if (O.iter >= cfg["min_settle_steps"] and state["ratio"] < cfg["settle_tolerance"]) or O.iter >= cfg[
        "max_settle_steps"
    ]:
        O.pause()


t0, c0 = time.perf_counter(), time.process_time()
O.run()
O.wait()
t_settle, c_settle = time.perf_counter() - t0, time.process_time() - c0
settle_steps = O.iter

if cfg.get("make"):
    # packing mode: the settled spheres are the packing, written as gelsweep reads it
    with open(cfg["packing_out"], "w") as f:
        f.write("x,y,r\n")
        for i in spheres:
            p = O.bodies[i].state.pos
            f.write(f"{p[0]!r},{p[1]!r},{radius[i]!r}\n")
    json.dump(
        {"particles": n, "settle_steps": settle_steps, "settle_unbalanced": state["ratio"], "settle_wall_s": t_settle},
        open(out_path, "w"),
    )
    sys.exit(0)

top = max(O.bodies[i].state.pos[1] + radius[i] for i in spheres)
area = sum(math.pi * radius[i] ** 2 for i in spheres)
porosity = 1.0 - area / (L * top)
platen = O.bodies.append(utils.wall((0, top, 0), axis=1, material="wall"))
O.bodies[platen].state.vel = (0, -cfg["platen_speed"], 0)
settler.dead = True

rec = {"h0": None, "strain": [], "stress": [], "seat_iter": None}


def record():
    h = O.bodies[platen].state.pos[1]
    stress = O.forces.f(platen)[1] / (L * t_stress)
    if rec["h0"] is None:
        if stress < cfg["seating_stress"]:
            return
        rec["h0"], rec["seat_iter"] = h, O.iter
    strain = (rec["h0"] - h) / rec["h0"]
    rec["strain"].append(strain)
    rec["stress"].append(stress)
    if strain >= cfg["max_strain"]:
        O.pause()


O.engines = O.engines + [PyRunner(command="record()", iterPeriod=cfg["record_steps"])]
t1, c1 = time.perf_counter(), time.process_time()
O.run()
O.wait()
t_test, c_test = time.perf_counter() - t1, time.process_time() - c1

json.dump(
    {
        "particles": n,
        "settle_steps": settle_steps,
        "settle_unbalanced": state["ratio"],
        "settle_wall_s": t_settle,
        "porosity": porosity,
        "top_m": top,
        "height_m": rec["h0"],
        "steps": O.iter,
        "test_wall_s": t_test,
        "wall_s": t_settle + t_test,
        "cpu_s": c_settle + c_test,
        "strain": rec["strain"],
        "stress_Pa": rec["stress"],
        "threads": O.numThreads,
    },
    open(out_path, "w"),
)
