"""A disc on an inclined wall: sticking, sliding with Coulomb friction, rolling."""

from __future__ import annotations

import math

import numpy as np
import pytest
from dem_helpers import run_free

from gelsweep.engine.model import WorldSpec, critical_timestep
from gelsweep.engine.params import Material

G = 9.81
R = 0.2e-3


def incline_world(theta_deg, mu, rotation, mass_model="disc"):
    th = math.radians(theta_deg)
    # a sphere of r = 0.2 mm is ~4000× lighter than a disc of t = 1 m: soften its
    # contact by the same factor so that both take the same number of steps
    modulus = 3.9e3 if mass_model == "disc" else 3.9e3 * (4.0 / 3.0 * R)
    mat = Material(
        modulus=modulus,
        cor=0.3,
        friction=mu,
        wall_friction=mu,
        local_damping=0.0,
        gravity=G,
        rotation=rotation,
        mass_model=mass_model,
        stiffness_ratio=1.0,
    )
    down = np.array([math.cos(th), -math.sin(th)])
    up_normal = np.array([math.sin(th), math.cos(th)])
    L = 0.05
    wall = np.array([[-0.01 * down[0], -0.01 * down[1], L * down[0], L * down[1]]])
    m = mat.density * math.pi * R * R * mat.thickness if mass_model == "disc" else mat.density * 4 / 3 * math.pi * R**3
    kn = mat.modulus * mat.thickness
    delta_eq = m * G * math.cos(th) / kn  # rest on the wall at its static overlap
    x0 = 0.002 * down + (R - delta_eq) * up_normal
    dt = 0.05 * critical_timestep(mat, R, R)
    spec = WorldSpec(mat, x0[None, :], np.array([R]), lo=(-0.02, -0.06), hi=(0.06, 0.02), dt=dt, walls=wall)
    return spec, down


def along_slope_acceleration(spec, down, device, t_end=0.04):
    every = 20
    n = int(t_end / spec.dt)
    t, x, v, w, _, _ = run_free([spec], n, every, device)
    s = (x[:, 0, :] - spec.x[0]) @ down
    sel = t[:, 0] > 0.25 * t_end  # skip the normal bounce while the contact settles
    tt = t[sel, 0]
    c = np.polyfit(tt, s[sel], 2)
    return 2 * c[0], s, w


@pytest.mark.parametrize("theta,mu", [(20.0, 0.5), (30.0, 0.7)])
def test_disc_sticks_below_friction_angle(device, theta, mu):
    # tan θ < μ and no rotation: static friction holds; the disc only creeps by the
    # shear spring's elastic stretch m g sin θ / k_s (≈ 1e-6 m here), far below the
    # ½ g (sin θ - μ cos θ) t² it would slide if friction failed.
    spec, down = incline_world(theta, mu, rotation=False)
    a, s, _ = along_slope_acceleration(spec, down, device)
    m = spec.material.density * math.pi * R * R
    ks = spec.material.modulus * spec.material.thickness / spec.material.stiffness_ratio
    assert abs(s[-1]) < 3 * m * G * math.sin(math.radians(theta)) / ks
    assert abs(a) < 0.01 * G


@pytest.mark.parametrize("theta,mu", [(30.0, 0.2), (40.0, 0.5)])
def test_disc_slides_with_coulomb_friction(device, theta, mu):
    # a = g (sin θ - μ cos θ) for a non-rotating block on an incline. Once the normal
    # bounce has decayed (e = 0.3) the normal force is m g cos θ to within float32
    # round-off, and the shear force sits exactly at the Coulomb cap: 1 % of a.
    spec, down = incline_world(theta, mu, rotation=False)
    a, _, _ = along_slope_acceleration(spec, down, device)
    th = math.radians(theta)
    assert a == pytest.approx(G * (math.sin(th) - mu * math.cos(th)), rel=0.01)


@pytest.mark.parametrize("mass_model,factor", [("disc", 2 / 3), ("sphere", 5 / 7)])
def test_rolling_without_slip(device, mass_model, factor):
    # rolling without slip: a = g sin θ / (1 + I/(m r²)): 2/3 g sin θ for a disc,
    # 5/7 g sin θ for a sphere. μ = 0.8 > tan θ/3 so the contact never slides. The
    # shear spring lets the contact point oscillate (period ~ 2π sqrt(m/k_s) ≪ fit
    # window), which averages out of a quadratic fit: 1 %.
    spec, down = incline_world(25.0, 0.8, rotation=True, mass_model=mass_model)
    a, s, w = along_slope_acceleration(spec, down, device)
    assert a == pytest.approx(factor * G * math.sin(math.radians(25.0)), rel=0.01)
    # and it really rolls: spin × radius matches the speed along the slope
    assert abs(w[-1, 0]) * R == pytest.approx(a * 0.04, rel=0.05)
