"""Scenario ``collision``: two discs meet in free space; the measured normal COR.

Reference: with the `full` dashpot the linear spring-dashpot's restitution is exactly
the `e` used to derive β (seed eq 2.12, corrected), up to time-step error.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from ..model import WorldSpec, critical_timestep
from ..params import Param, material_from, material_params
from .base import Case, Scenario, require
from .common import run_batch, with_overrides

wp.set_module_options({"enable_backward": False})  # no gradients are taken: skip compiling the adjoint kernels

PARAMS = with_overrides(material_params(), cor=0.5, gravity=0.0, local_damping=0.0, timestep_factor=0.0025) + (
    Param("radius_a", 0.2e-3, "m", "radius of disc a", float, low=0.0, low_open=True),
    Param("radius_b", 0.2e-3, "m", "radius of disc b", float, low=0.0, low_open=True),
    Param("speed", 0.01, "m/s", "relative approach speed", float, low=0.0, low_open=True),
    Param(
        "angle",
        0.0,
        "deg",
        "impact angle between the velocity and the line of centres",
        float,
        low=0.0,
        high=90.0,
        high_open=True,
    ),
)


@wp.kernel
def update_collision_worlds(
    world_particle_start: wp.array(dtype=int),
    particle_x: wp.array(dtype=wp.vec2),
    particle_v: wp.array(dtype=wp.vec2),
    particle_w: wp.array(dtype=float),
    particle_radius: wp.array(dtype=float),
    world_time: wp.array(dtype=wp.float64),
    # outputs
    world_status: wp.array(dtype=int),
    col_phase: wp.array(dtype=int),
    col_vn: wp.array(dtype=wp.vec2),
    col_t: wp.array(dtype=wp.vec2),
):
    w = wp.tid()
    if world_status[w] != 0:
        return
    a = world_particle_start[w]
    b = a + 1
    d = particle_x[b] - particle_x[a]
    dist = wp.length(d)
    overlap = particle_radius[a] + particle_radius[b] - dist
    n = d / dist
    vn = wp.dot(particle_v[b] - particle_v[a], n)
    ph = col_phase[w]
    if ph == 0 and overlap > 0.0:
        # velocities are still those before the contact acted
        col_phase[w] = 1
        col_vn[w] = wp.vec2(vn, 0.0)
        col_t[w] = wp.vec2(float(world_time[w]), 0.0)
    elif ph == 1 and overlap <= 0.0:
        col_phase[w] = 2
        col_vn[w] = wp.vec2(col_vn[w][0], vn)
        col_t[w] = wp.vec2(col_t[w][0], float(world_time[w]))
        world_status[w] = 1


def _build(case: Case):
    p = case.params
    mat = material_from(p)
    ra, rb = p["radius_a"], p["radius_b"]
    ang = math.radians(p["angle"])
    gap = 0.05 * min(ra, rb)
    # b starts to the right of a, offset sideways so that the impact is oblique
    off = (ra + rb) * math.sin(ang)
    along = math.sqrt((ra + rb) ** 2 - off**2) + gap
    x = np.array([[0.0, 0.0], [along, off]])
    v = np.array([[0.5 * p["speed"], 0.0], [-0.5 * p["speed"], 0.0]])
    span = 4.0 * (ra + rb)
    dt = p["timestep_factor"] * critical_timestep(mat, min(ra, rb), max(ra, rb))
    # collision verifies restitution: overlap is large for soft fast discs, not a failure
    # the contact lasts ~π·sqrt(m_c/k) and starts after gap/speed: the step limit bounds both
    approach = float(np.linalg.norm(x[1] - x[0])) - (ra + rb)
    limit = (
        int(
            10 * (approach / abs(v[0, 0] - v[1, 0])) / dt
            + 20 * math.pi / dt * critical_timestep(mat, min(ra, rb), max(ra, rb))
        )
        + 1000
    )
    return WorldSpec(
        mat, x, np.array([ra, rb]), lo=(-span, -span), hi=(span, span), dt=dt, v=v, overlap_limit=2.0, max_steps=limit
    )


def _simulate(specs, device, progress):
    from ..model import Batch
    from ..solver import Simulator

    batch = Batch(specs, device=device)
    W = len(specs)
    phase = wp.zeros(W, dtype=int, device=device)
    vn = wp.zeros(W, dtype=wp.vec2, device=device)
    tt = wp.zeros(W, dtype=wp.vec2, device=device)

    def update(sim):
        b = sim.b
        wp.launch(
            update_collision_worlds,
            W,
            inputs=[
                b.model.world_particle_start,
                b.state.particle_x,
                b.state.particle_v,
                b.state.particle_w,
                b.state.particle_radius,
                b.state.world_time,
            ],
            outputs=[b.state.world_status, phase, vn, tt],
            device=device,
        )

    sim = Simulator(batch, update)
    wall = sim.run(
        max(s.max_steps for s in specs),
        chunk=500,
        progress=(lambda st: progress(float(np.mean(st != 0)), "collision")) if progress else None,
    )
    status = batch.state.world_status.numpy()
    reasons = sim.failure_reasons()
    vn_np, tt_np, steps = vn.numpy(), tt.numpy(), batch.state.world_step.numpy()
    v_final = batch.state.particle_v.numpy()
    w_final = batch.state.particle_w.numpy()
    outs = []
    for k, s in enumerate(specs):
        if status[k] != 1:
            outs.append({"status": "failed", "error": reasons[k]})
            continue
        m = [_mass(s, r) for r in s.radius]
        i0 = 2 * k
        ke0 = sum(0.5 * mi * float(np.dot(vi, vi)) for mi, vi in zip(m, s.v))
        ke1 = sum(0.5 * mi * float(np.dot(v_final[i0 + j], v_final[i0 + j])) for j, mi in enumerate(m))
        ke1 += sum(0.5 * _inertia(s, r, mi) * float(w_final[i0 + j]) ** 2 for j, (r, mi) in enumerate(zip(s.radius, m)))
        outs.append(
            {
                "status": "done",
                "metrics": {
                    "measured_cor": float(-vn_np[k, 1] / vn_np[k, 0]),
                    "contact_duration_s": float(tt_np[k, 1] - tt_np[k, 0]),
                    "kinetic_energy_ratio": ke1 / ke0,
                    "dt_s": s.dt,
                    "steps": int(steps[k]),
                    "particle_steps": int(steps[k]) * 2,
                    "wall_time_s": wall,
                },
            }
        )
    return outs


def _mass(s: WorldSpec, r: float) -> float:
    m = s.material
    if m.mass_model == "sphere":
        return m.density * 4.0 / 3.0 * math.pi * r**3
    return m.density * math.pi * r * r * m.thickness


def _inertia(s: WorldSpec, r: float, m: float) -> float:
    return (0.4 if s.material.mass_model == "sphere" else 0.5) * m * r * r


class CollisionScenario(Scenario):
    name = "collision"
    description = "Two discs collide in free space; reports the measured normal coefficient of restitution."
    params = PARAMS
    series_columns = {}

    def check(self, p):
        require(p["speed"] > 0, "speed", "must be > 0 m/s")

    def implied_particles(self, p):
        return 2

    def build(self, case):
        return _build(case)

    def run(self, cases, device="cpu", progress=None):
        return run_batch(cases, _build, _simulate, device, progress)
