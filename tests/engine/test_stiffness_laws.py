"""The harmonic stiffness law (YADE's FrictMat): unequal spheres stacked on a floor."""

from __future__ import annotations

import math

import numpy as np
import pytest
from dem_helpers import run_free

from gelsweep.engine.model import WorldSpec, critical_timestep
from gelsweep.engine.params import Material

G = 9.81


def test_harmonic_law_static_overlaps_of_unequal_spheres(device):
    # Two spheres stacked on a floor, at rest: k_n = 2E R_a R_b/(R_a+R_b) between them and
    # E R_b against the floor (the wall is a mirror sphere of R_b), so the overlaps are
    # δ_ab = m_a g/k_ab and δ_floor = (m_a + m_b) g/(E R_b). δ ≈ 1e-6 m, which float32 positions
    # near 5e-4 m resolve to ~1e-10 m; 0.2 s of α = 0.7 damping leaves the ~3 ms oscillation
    # far below 1e-3 of δ: tolerance 0.5 %.
    ra, rb = 1.0e-4, 2.5e-4
    mat = Material(
        modulus=300.0,
        stiffness_law="harmonic",
        mass_model="sphere",
        cor=1.0,
        friction=0.0,
        wall_friction=0.0,
        local_damping=0.7,
        gravity=G,
        stiffness_ratio=1.0,
    )
    ma, mb = (mat.density * 4.0 / 3.0 * math.pi * r**3 for r in (ra, rb))
    k_ab = 2.0 * mat.modulus * ra * rb / (ra + rb)
    k_floor = mat.modulus * rb
    d_ab, d_floor = ma * G / k_ab, (ma + mb) * G / k_floor
    # start at the expected rest state plus a 20 % error, so the spheres must find it
    yb = rb - 1.2 * d_floor
    x0 = np.array([[0.0, yb], [0.0, yb + ra + rb - 1.2 * d_ab]])
    dt = 0.1 * critical_timestep(mat, ra, rb)
    spec = WorldSpec(
        mat,
        x0,
        np.array([rb, ra]),
        lo=(-2e-3, -1e-3),
        hi=(2e-3, 2e-3),
        dt=dt,
        walls=np.array([[-1e-3, 0.0, 1e-3, 0.0]]),
    )
    _, x, _, _, _, _ = run_free([spec], int(0.2 / dt), int(0.2 / dt) // 4, device)
    y_big, y_small = x[-1, 0, 1], x[-1, 1, 1]
    assert rb - y_big == pytest.approx(d_floor, rel=5e-3)
    assert (ra + rb) - (y_small - y_big) == pytest.approx(d_ab, rel=5e-3)
    # the size-free law would have given the pair 2E min(R)t/(R_a+R_b) = 171 N/m, not 0.021 N/m
    assert k_ab < 1e-3 * mat.modulus * mat.thickness * 2 * ra / (ra + rb)
