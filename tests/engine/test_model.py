"""Batch construction limits and the neighbour-row rebuild, without a scenario."""

from __future__ import annotations

import numpy as np
import pytest
from dem_helpers import run_free

from gelsweep.engine.model import Batch, WorldSpec, critical_timestep
from gelsweep.engine.params import Material
from gelsweep.engine.solver import Simulator

R = 1e-4


def test_row_capacity_beyond_the_local_row_is_rejected_by_name():
    mat = Material(gravity=0.0)
    spec = WorldSpec(mat, np.array([[0.0, 0.0]]), np.array([R]), lo=(-0.01, -0.01), hi=(0.01, 0.01), dt=1e-6)
    for bad in (0, 17):
        with pytest.raises(ValueError, match="row_capacity"):
            Batch([spec], row_capacity=bad)


def test_a_disc_crossing_many_skins_still_meets_its_target(device):
    # A disc starts 40 R from a resting one (far beyond the skin of 0.2 R, so the two are not
    # in each other's rows) and moves at v0 towards it, no gravity, no damping. Its rows must
    # be rebuilt on the way (about every 0.1 R of travel) or it passes straight through.
    # Reference, linear contact with e = 0.5 and equal masses: momentum conservation and
    # v_b - v_a = e·v0 after the impact give v_b = (1 + e)/2 · v0 = 0.75 v0, exact up to the
    # leapfrog dashpot's O(dt/t_c) lag: dt = 0.05 dt_crit spans ~110 steps of contact
    # (t_c = π/sqrt(2k_n/m (1-β²))), so ~1 % and 2 % is a loose bound; v_a = (1 - e)/2 · v0
    # = 0.25 v0 carries the same absolute error, 0.02 · 0.75 v0 = 6 % of it.
    mat = Material(gravity=0.0, local_damping=0.0, cor=0.5)
    v0 = 0.1
    x = np.array([[-40 * R, 0.0], [0.0, 0.0]])
    dt = 0.05 * critical_timestep(mat, R, R)
    spec = WorldSpec(
        mat, x, np.array([R, R]), lo=(-0.01, -0.01), hi=(0.01, 0.01), dt=dt, v=np.array([[v0, 0.0], [0.0, 0.0]])
    )
    travel_steps = int(38 * R / v0 / dt)
    _, xs, vs, _, _, _ = run_free([spec], 2 * travel_steps, travel_steps, device=device)
    assert vs[-1][1][0] == pytest.approx(0.75 * v0, rel=0.02)
    assert vs[-1][0][0] == pytest.approx(0.25 * v0, rel=0.06)


def test_a_teleported_disc_is_in_its_partners_row_at_the_next_step():
    # A host write to the positions is not seen by the integrator's rebuild test:
    # rebuild_neighbors() must make the next step rebuild, so a disc moved from 40 R away to
    # an overlap of 0.01 R feels the contact at once: F = k_n δ with the deformability law's
    # k_n = E_c t for equal radii (no damping at rest, no gravity). The overlap 1e-6 m is the
    # difference of float32 coordinates of ~2e-4 m (spacing ~3e-11 m): 3e-5 relative, well
    # inside 1e-3.
    mat = Material(gravity=0.0, local_damping=0.0, cor=1.0)
    x = np.array([[-40 * R, 0.0], [0.0, 0.0]])
    spec = WorldSpec(
        mat, x, np.array([R, R]), lo=(-0.01, -0.01), hi=(0.01, 0.01), dt=0.02 * critical_timestep(mat, R, R)
    )
    b = Batch([spec])
    sim = Simulator(b)
    sim.step()
    b.state.particle_x.assign(np.array([[-1.99 * R, 0.0], [0.0, 0.0]], dtype=np.float32))
    sim.rebuild_neighbors()
    sim.step()
    kn = mat.modulus * mat.thickness
    assert b.state.particle_f.numpy()[0, 0] == pytest.approx(-kn * 0.01 * R, rel=1e-3)


def test_a_world_stops_at_its_own_step_limit_in_a_longer_batch(device):
    # batch invariance: a world whose step limit is 300 stops there even when its batch runs
    # 2000 steps for a longer world: the same positions, step count and reason as alone
    # (bit for bit on CUDA too: two free discs, no contact, so no float atomics)
    mat = Material(local_damping=0.0)
    dt = 0.05 * critical_timestep(mat, R, R)

    def falling(limit):
        x = np.array([[0.0, 0.0], [4 * R, 0.0]])
        return WorldSpec(mat, x, np.array([R, R]), lo=(-0.01, -0.01), hi=(0.01, 0.01), dt=dt, max_steps=limit)

    alone = Batch([falling(300)], device=device)
    a = Simulator(alone)
    a.run(300, chunk=128)
    both = Batch([falling(300), falling(2000)], device=device)
    s = Simulator(both)
    s.run(2000, chunk=128)
    reason = "step limit reached before the scenario finished"
    assert a.failure_reasons() == [reason]
    assert s.failure_reasons() == [reason, reason]
    assert both.state.world_step.numpy().tolist() == [300, 2000]
    assert alone.state.world_step.numpy().tolist() == [300]
    np.testing.assert_array_equal(both.state.particle_x.numpy()[:2], alone.state.particle_x.numpy())
    np.testing.assert_array_equal(both.state.particle_v.numpy()[:2], alone.state.particle_v.numpy())
