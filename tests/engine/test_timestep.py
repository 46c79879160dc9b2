"""The critical time step: the engine's leapfrog goes unstable where the damped limit says.

A disc squeezed between two fixed walls is a linear oscillator while its perturbation
stays far below the preload overlap δ0. Its two modes are the ones
:func:`gelsweep.engine.model.critical_timestep` bounds for a pair, with wall masses:

- normal (walls at x = ±(R - δ0), kick v_x): m x'' = -2 k_n x - 2 η_n x', η_n = 2 β_n
  sqrt(m k_n), so ω = sqrt(2 k_n/m) and ζ = sqrt(2) β_n;
- spin (same walls, kick ω_z, no slip): I θ'' = -2 k_s R² θ - 2 η_s R² θ',
  I = m R²/2, so ω = 2 sqrt(k_s/m) and ζ = 2 β_s.

The leapfrog step with the dashpot on v_(n-1/2) is stable for ω·dt < 2(sqrt(1+ζ²) - ζ)
(:func:`gelsweep.engine.model._damped_limit`). At 0.9 of that limit every root has |λ| < 1, so the
kick's amplitude cannot grow; at 1.1 one root is below -1 and the amplitude grows as
|λ|ⁿ, |λ| >= 1.27 for the damping ratios tested (the roots are computed in the test).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from dem_helpers import run_free

from gelsweep.engine.model import WorldSpec, _damped_limit, critical_timestep
from gelsweep.engine.params import Material, cor_to_damping_ratio

R = 2e-4
DELTA0 = 0.02 * R
STEPS = 120
WINDOW = 30
AMP = 1e-3 * DELTA0  # perturbation amplitude [m]: the contacts stay linear (never open or slip)


def _roots(h: float, zeta: float) -> np.ndarray:
    # characteristic polynomial of x_(n+1) - x_n = (1 - 2ζh)(x_n - x_(n-1)) - h² x_n
    return np.abs(np.roots([1.0, -(2.0 - 2.0 * zeta * h - h * h), 1.0 - 2.0 * zeta * h]))


def _squeezed(mat: Material, dt: float, kick: str) -> WorldSpec:
    g = R - DELTA0
    L = 10 * R
    walls = np.array([[-g, -L, -g, L], [g, L, g, -L]])
    m = mat.density * math.pi * R * R * mat.thickness
    kn = mat.modulus * mat.thickness
    v = np.zeros((1, 2))
    w = np.zeros(1)
    if kick == "normal":
        v[0, 0] = AMP * math.sqrt(2 * kn / m)
    else:
        w[0] = AMP / R * 2 * math.sqrt(kn / mat.stiffness_ratio / m)
    return WorldSpec(mat, np.zeros((1, 2)), np.array([R]), lo=(-L, -L), hi=(L, L), dt=dt, walls=walls, v=v, w=w)


@pytest.mark.parametrize("cor", [0.1, 0.5, 1.0])
@pytest.mark.parametrize("mode", ["normal", "spin"])
def test_leapfrog_goes_unstable_at_the_damped_limit(device, cor, mode):
    beta = cor_to_damping_ratio(cor)
    # stiffness_ratio picks the mode under test: k_s = 0.25 k_n leaves the spin mode soft
    # beside the normal one, and k_s = 4 k_n the other way round
    mat = Material(
        gravity=0.0,
        local_damping=0.0,
        cor=cor,
        friction=1e3,
        wall_friction=1e3,
        stiffness_ratio=4.0 if mode == "normal" else 0.25,
    )
    m = mat.density * math.pi * R * R * mat.thickness
    kn = mat.modulus * mat.thickness
    if mode == "normal":
        omega, zeta = math.sqrt(2 * kn / m), math.sqrt(2) * beta
    else:
        omega, zeta = 2 * math.sqrt(kn / mat.stiffness_ratio / m), 2 * beta
    limit = _damped_limit(omega, zeta)
    assert _roots(0.9 * omega * limit, zeta).max() <= 1.0 + 1e-9
    assert _roots(1.1 * omega * limit, zeta).max() ** (STEPS - WINDOW) > 1e6
    specs = [_squeezed(mat, s * limit, mode) for s in (0.9, 1.1)]
    _, x, _, w, _, _ = run_free(specs, STEPS, 1, device=device)
    signal = np.abs(x[:, :, 0]) if mode == "normal" else np.abs(w)
    signal = np.nan_to_num(signal, nan=np.inf)
    kick = AMP if mode == "normal" else abs(specs[1].w[0])
    # stable (0.9): bounded by the kick's leapfrog amplitude, at most 1/sqrt(1 - h²/4) =
    # 2.3× the kick undamped (h = 1.8), so 5× bounds it; and no growth between the first
    # and last windows (1.5 allows for where the samples of a ~3.5-step period fall).
    # unstable (1.1): linear growth beyond 1e6 over the run, capped near δ0/amplitude = 1e3
    # once a contact opens, so > 100× the kick is a clear margin
    assert signal[:, 0].max() <= 5 * kick
    assert signal[-WINDOW:, 0].max() <= 1.5 * signal[:WINDOW, 0].max()
    assert signal[:, 1].max() > 100 * kick


def test_the_critical_step_is_the_stiffer_pair_mode():
    # pair of equal discs (m_min, R): normal ω² = 2 k_n/m, ζ = β_n; contact-point shear
    # ω² = 6 k_s/m (translations and spins), ζ = sqrt(3) β_s
    mat = Material()
    m = mat.density * math.pi * R * R * mat.thickness
    kn = mat.modulus * mat.thickness
    ks = kn / mat.stiffness_ratio
    b = cor_to_damping_ratio(mat.cor)
    expect = min(_damped_limit(math.sqrt(2 * kn / m), b), _damped_limit(math.sqrt(6 * ks / m), math.sqrt(3) * b))
    assert critical_timestep(mat, R, R) == pytest.approx(expect, rel=1e-12)
    # the old undamped one-particle estimate 2 sqrt(m/max(k_n, 2 k_s)) is 4.3× too long here
    assert 2 * math.sqrt(m / max(kn, 2 * ks)) / expect == pytest.approx(4.25, rel=0.01)


def test_rolling_resistance_adds_its_spring_mode():
    # rolling spring k_r = 2.25 k_n μ_r² R_r², stiffest on a wall (R_r = R): ω² = k_r/I =
    # 4.5 μ_r² k_n/m for a disc. With k_n/k_s = 4.5 (shear ω² = 6 k_s/m = 1.33 k_n/m), cor 1
    # (undamped: limits 2/ω) and μ_r = 1 it is the stiffest mode (normal: 2 k_n/m)
    mat = Material(stiffness_ratio=4.5, cor=1.0, rolling_friction=1.0)
    m = mat.density * math.pi * R * R * mat.thickness
    kn = mat.modulus * mat.thickness
    assert critical_timestep(mat, R, R) == pytest.approx(2 / math.sqrt(4.5 * kn / m), rel=1e-12)
    assert critical_timestep(Material(stiffness_ratio=4.5, cor=1.0), R, R) == pytest.approx(
        2 / math.sqrt(2 * kn / m), rel=1e-12
    )


def _hanging(A: float, z0: float, dt: float, amp: float) -> WorldSpec:
    """A disc held under a ceiling wall (y = 0) by van der Waals against gravity, kicked."""
    from gelsweep.engine.params import Cohesion

    mat = Material(local_damping=0.0)
    m = mat.density * math.pi * R * R * mat.thickness
    k_ramp = A * (R / 2) / (6 * z0**3)  # the wall is a mirror disc: R_eq = R/2
    gap = m * mat.gravity / k_ramp  # the ramp's pull k_ramp·z balances the weight
    assert 0 < gap < z0
    L = 10 * R
    return WorldSpec(
        mat,
        np.array([[0.0, -(R + gap)]]),
        np.array([R]),
        lo=(-L, -L),
        hi=(L, L),
        dt=dt,
        walls=np.array([[L, 0.0, -L, 0.0]]),
        v=np.array([[0.0, amp * math.sqrt(k_ramp / m)]]),
        cohesion=Cohesion(vdw=True, hamaker=A, z0=z0),
    )


def test_the_seed_vdw_ramp_is_a_spring_the_step_must_resolve(device):
    # Under the seed law the force below z0 is linear in the gap, A R_eq z/(6 z0³): a spring
    # of stiffness k_v = A R_eq/(6 z0³) (the cut-off law is constant there: no stiffness). A
    # disc hanging from a ceiling by it, below its weight's gap z* = m g/k_v, oscillates
    # undamped (no contact, no local damping) at ω² = k_v/m: the leapfrog is stable for
    # ω dt < 2 (the damped limit at ζ = 0), as for the contact modes above: bounded at 0.9
    # of it, growing as |λ|ⁿ at 1.1. z0 = 1 µm keeps the 1 % kick (5e-9 m) far above the
    # coordinates' float32 resolution (1.5e-11 m); A then puts z* at z0/2.
    mat = Material(local_damping=0.0)
    m = mat.density * math.pi * R * R * mat.thickness
    z0 = 1e-6
    A = 6 * z0**3 * m * mat.gravity / (0.5 * z0 * (R / 2))
    omega = math.sqrt(A * (R / 2) / (6 * z0**3) / m)
    amp = 0.01 * 0.5 * z0
    specs = [_hanging(A, z0, s * 2 / omega, amp) for s in (0.9, 1.1)]
    _, x, _, _, _, _ = run_free(specs, STEPS, 1, device=device)
    y = np.nan_to_num(np.abs(x[:, :, 1] - x[0, :, 1]), nan=np.inf)
    assert y[:, 0].max() <= 5 * amp
    assert y[:, 1].max() > 100 * amp
    # critical_timestep takes the ramp as a pair mode: R_eq = r_max/2 on the reduced mass
    # m_min/2, so ω² = 2 k_v/m. At A = 1e-19 J, z0 = 0.5 nm, r_max = 0.4 mm, k_v = 6.8 k_n:
    # the stiffest mode, undamped (its limit 2/ω), with cor 1 and k_n/k_s = 4.5 as above
    from gelsweep.engine.params import material_from, validate_params
    from gelsweep.engine.scenarios.repose import PARAMS

    values = validate_params(PARAMS, {"vdw": True, "hamaker": 1e-19, "z0": 0.5e-9, "cor": 1.0, "stiffness_ratio": 4.5})
    ramp_mat = material_from(values)
    k_v = 1e-19 / (6 * 0.5e-9**3) * (2 * R / 2)
    assert ramp_mat.vdw_ramp * (2 * R / 2) == pytest.approx(k_v)
    assert critical_timestep(ramp_mat, R, 2 * R) == pytest.approx(2 / math.sqrt(2 * k_v / m), rel=1e-12)
    assert critical_timestep(ramp_mat, R, 2 * R, frictionless=True) == critical_timestep(
        material_from({**values, "vdw": False}), R, 2 * R, frictionless=True
    )
    # the cut-off law has no ramp, vdW off none either
    assert material_from({**values, "vdw_law": "cutoff"}).vdw_ramp == 0.0
    assert material_from({**values, "vdw": False}).vdw_ramp == 0.0
