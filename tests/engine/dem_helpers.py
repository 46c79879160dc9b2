"""Scenario-free runner for small verification worlds."""

from __future__ import annotations

import numpy as np

# a CPU-sized extrusion syringe: ~210 discs of r = 10 µm, a 5-diameter needle, a short fast stroke
TINY_SYRINGE = dict(
    barrel_width=0.3e-3,
    nozzle_diameter=0.1e-3,
    needle_length=0.1e-3,
    fill_height=0.3e-3,
    standoff=0.1e-3,
    substrate_width=0.6e-3,
    piston_speed=5e-3,
    piston_travel=0.15e-3,
    sample_interval=2e-4,
    steady_fraction=0.4,
)


def run_free(specs, n_steps: int, every: int, device: str = "cpu"):
    """Advance worlds with no scenario logic; sample positions, velocities and spins.

    Returns (t [s] per world, x, v, w) with x/v shaped (samples, particles, 2).
    """
    from gelsweep.engine.model import Batch
    from gelsweep.engine.solver import Simulator

    b = Batch(specs, device=device)
    sim = Simulator(b)
    xs, vs, ws, ts = [], [], [], []
    for _ in range(n_steps // every):
        sim.steps(every)
        xs.append(b.state.particle_x.numpy().copy())
        vs.append(b.state.particle_v.numpy().copy())
        ws.append(b.state.particle_w.numpy().copy())
        ts.append(b.state.world_time.numpy().copy())
    return np.array(ts), np.array(xs), np.array(vs), np.array(ws), b, sim
