"""A wall is skipped by its bounding box only where it cannot touch: contacts at a segment's end are all found.

Reference: a disc of radius R against the end point of a segment (a wall is a mirror disc
of the same radius) feels the linear spring k_n δ along the line from the end point to its
centre, k_n = E t for the default law with equal radii. At 45° from the end the disc's
centre lies 0.7 R beyond the segment's bounding box in each axis, inside the skip's 1.01 R
margin; a disc whose centre is 1.005 R past the end along the wall is in the margin too but
out of reach. Tolerance: float32 positions near 1e-2 m resolve ~1e-9 m against δ = 1e-6 m,
so the force to 1e-3 relative.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gelsweep.engine.model import Batch, WorldSpec, critical_timestep
from gelsweep.engine.params import Material
from gelsweep.engine.solver import Simulator

R = 1e-4


def _force_on(x: float, y: float) -> np.ndarray:
    mat = Material()
    spec = WorldSpec(
        mat,
        np.array([[x, y]]),
        np.array([R]),
        lo=(-0.01, -0.01),
        hi=(0.01, 0.01),
        dt=0.01 * critical_timestep(mat, R, R),
        walls=np.array([[-0.005, 0.0, 0.0, 0.0]]),  # a floor ending at x = 0
    )
    b = Batch([spec], device="cpu")
    Simulator(b).step()
    return b.state.particle_f.numpy()[0].astype(float)


@pytest.mark.parametrize("angle", [30.0, 45.0, 60.0, 89.0])
def test_contact_beyond_a_segment_end_is_found(angle):
    mat = Material()
    delta = 0.01 * R
    a = math.radians(angle)
    d = R - delta
    f = _force_on(d * math.cos(a), d * math.sin(a))
    kn = mat.modulus * mat.thickness
    assert np.linalg.norm(f) == pytest.approx(kn * delta, rel=1e-3)
    assert f / np.linalg.norm(f) == pytest.approx([math.cos(a), math.sin(a)], abs=1e-3)


def test_a_disc_past_the_end_within_the_margin_feels_nothing():
    assert not np.any(_force_on(1.005 * R, 0.0))
