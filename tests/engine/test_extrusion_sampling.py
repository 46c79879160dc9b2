"""Contact-force sampling: region assignment and the force-chain component ratio on hand-made contacts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gelsweep.engine.geometry import REGIONS, Syringe
from gelsweep.engine.kernels.sampling import ContactSampler, force_chain_ratio
from gelsweep.engine.model import Batch, WorldSpec
from gelsweep.engine.params import Material

R = 10e-6
OVERLAP = 0.02 * R


def pair(centre, angle_deg):
    """Two discs of radius R overlapping by OVERLAP, line of centres at angle_deg, contact point at centre."""
    a = math.radians(angle_deg)
    n = np.array([math.cos(a), math.sin(a)])
    half = R - 0.5 * OVERLAP
    c = np.asarray(centre, float)
    return [c - half * n, c + half * n]


def sample_once(x, regions, device="cpu", field=None):
    """Build rows for the discs at x, then sample them into slot 0 (no step: forces from the positions)."""
    import warp as wp

    from gelsweep.engine.solver import Simulator

    x = np.asarray(x, float)
    mat = Material(gravity=0.0, friction=0.0)
    lo = x.min(axis=0) - 10 * R
    hi = x.max(axis=0) + 10 * R
    # a vanishing time step: one step builds the neighbour rows and leaves positions and
    # (zero) shear history as they are, to float32 rounding
    spec = WorldSpec(mat, x, np.full(len(x), R), lo=tuple(lo), hi=tuple(hi), dt=1e-15, overlap_limit=2.0)
    b = Batch([spec], device=device)
    Simulator(b).step()
    field = field or ((tuple(lo), tuple(hi), (4, 4)))
    s = ContactSampler(b, np.asarray(regions, float)[None], 1, [field], np.zeros(1, np.int32))
    s.launch(wp.array(np.zeros(1, np.int32), dtype=int, device=device))
    rs, fs = s.read()
    return rs[0, 0], fs[0], b


def test_contacts_land_in_the_region_of_their_contact_point(device):
    sy = Syringe(
        nozzle_diameter=200e-6,
        needle_length=0.5e-3,
        barrel_width=1e-3,
        cone_angle=45.0,
        fill_height=1e-3,
        standoff=0.3e-3,
        substrate_width=2e-3,
        radius=R,
        radius_max=1.2 * R,
    )
    boxes = sy.regions()
    centres = [0.5 * (b[:2] + b[2:]) for b in boxes]
    # one pair at each region's centre, one in the barrel (in no region)
    x = sum((pair(c, 90.0) for c in centres), []) + pair((0.0, sy.y_barrel_bottom + 0.3e-3), 90.0)
    rs, _, _ = sample_once(x, boxes, device)
    # reference: the spring force k_n δ with k_n = E_c·2·min(R_a,R_b)·t/(R_a+R_b) = E_c t for equal radii
    kn = Material().modulus * Material().thickness
    for k, name in enumerate(REGIONS):
        assert rs[k, 1] == 1.0, name  # exactly one contact (i < j counted once)
        assert rs[k, 0] == pytest.approx(kn * OVERLAP, rel=1e-3), name  # float32 positions: δ to ~1e-3


def test_force_chain_ratio_sign_follows_the_chain_direction(device):
    # μ_c = (Σ|f_y| - Σ|f_x|)/(Σ|f_y| + Σ|f_x|): a contact along angle a has |f_x| ∝ |cos a|,
    # |f_y| ∝ |sin a|, so vertical → +1, horizontal → -1, 45° → 0, and for a single
    # contact μ_c = (|sin a| - |cos a|)/(|sin a| + |cos a|)
    boxes = np.array(
        [[-1e-3, -1e-3, 1e-3, 1e-3], [2e-3, -1e-3, 4e-3, 1e-3], [5e-3, -1e-3, 7e-3, 1e-3], [8e-3, -1e-3, 10e-3, 1e-3]]
    )
    angles = (90.0, 0.0, 45.0, 70.0)
    x = sum((pair((0.5 * (b[0] + b[2]), 0.0), a) for b, a in zip(boxes, angles)), [])
    rs, _, _ = sample_once(x, boxes, device)
    mu = force_chain_ratio(rs[:, 2], rs[:, 3])
    for k, a in enumerate(angles):
        s, c = abs(math.sin(math.radians(a))), abs(math.cos(math.radians(a)))
        assert mu[k] == pytest.approx((s - c) / (s + c), abs=2e-3), a
    assert mu[0] > 0.99 and mu[1] < -0.99
    assert math.isnan(force_chain_ratio(0.0, 0.0))


def test_vertical_chain_under_a_loaded_piston_has_positive_ratio(device):
    # a single-file column of discs in a channel one diameter wide, pressed by a piston:
    # every contact is vertical, so μ_c = +1 (seed eq 5.1: chains along y give μ_c > 0)
    import warp as wp

    from gelsweep.engine.solver import Simulator

    n = 8
    x = np.array([[0.0, R + k * (2 * R - 0.01 * R)] for k in range(n)])
    top = x[-1, 1] + R
    walls = np.array(
        [
            [-R * 1.001, 0.0, -R * 1.001, top + 4 * R],
            [R * 1.001, 0.0, R * 1.001, top + 4 * R],
            [-2 * R, 0.0, 2 * R, 0.0],
            [-2 * R, top, 2 * R, top],
        ]
    )
    mat = Material(friction=0.5)
    dt = 1e-7
    spec = WorldSpec(
        mat,
        x,
        np.full(n, R),
        lo=(-5 * R, -5 * R),
        hi=(5 * R, top + 10 * R),
        dt=dt,
        walls=walls,
        wall_v=np.array([[0, 0], [0, 0], [0, 0], [0, -1e-3]]),
    )
    b = Batch([spec], device=device)
    sim = Simulator(b)
    sim.steps(200)
    box = np.array([[-2 * R, 0.0, 2 * R, top]])
    s = ContactSampler(b, box[None], 1, [((-2 * R, 0.0), (2 * R, top), (1, 1))], np.zeros(1, np.int32))
    s.launch(wp.array(np.zeros(1, np.int32), dtype=int, device=device))
    rs, fs = s.read()
    assert rs[0, 0, 0, 1] == n - 1
    assert b.state.wall_f.numpy()[3, 1] > 0.0  # the piston carries load
    assert force_chain_ratio(rs[0, 0, 0, 2], rs[0, 0, 0, 3]) > 0.99
    assert fs[0, 0, 1] == n - 1  # the field bin holds the same contacts
