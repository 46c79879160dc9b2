"""Model extensions (candidate causes for the measured-data analysis), each against its equation."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import warp as wp
from test_incline import G, R, along_slope_acceleration, incline_world

from gelsweep.engine.contact import maxwell_arm
from gelsweep.engine.model import Batch, WorldSpec, critical_timestep
from gelsweep.engine.params import Material, ParamError
from gelsweep.engine.solver import Simulator


def resting_disc(mat: Material, device: str, t_end: float = 0.03):
    """One disc dropped from touching height onto a floor; returns its overlap at rest [m]."""
    dt = 0.1 * critical_timestep(mat, R, R)
    spec = WorldSpec(
        mat,
        np.array([[0.0, R]]),
        np.array([R]),
        lo=(-0.01, -0.01),
        hi=(0.01, 0.01),
        dt=dt,
        walls=np.array([[-0.005, 0.0, 0.005, 0.0]]),
    )
    b = Batch([spec], device=device)
    Simulator(b).steps(int(t_end / dt))
    return R - float(b.state.particle_x.numpy()[0, 1]), spec


def test_power_law_spring_rest_overlap(device):
    # F = k_n δ (δ/δ_ref)^(m-1) = m_p g at rest, δ_ref = 0.05 R, k_n = E t (wall as a
    # mirror disc): δ = δ_ref (m_p g/(k_n δ_ref))^(1/m). m = 1.5: δ ≈ 1.1e-6 m, where
    # float32 positions near 2e-4 m resolve ~1e-11 m; the residual bounce after 30 ms of
    # α = 0.7 damping is far below 1 %: tolerance 1 %.
    mat = Material(local_damping=0.7, stiffness_exponent=1.5)
    delta, _ = resting_disc(mat, device)
    mp = mat.density * math.pi * R * R * mat.thickness
    kn = mat.modulus * mat.thickness
    dref = 0.05 * R
    expected = dref * (mp * G / (kn * dref)) ** (1 / 1.5)
    assert delta == pytest.approx(expected, rel=0.01)
    # and the linear law gives m_p g/k_n, 3× less stiff here: the two must differ
    assert abs(expected - mp * G / kn) > 0.5 * expected


def test_viscoelastic_arm_relaxes_at_rest(device):
    # at rest the Maxwell arm relaxes (F_1 ∝ e^(-t/τ)) and the disc sits at the elastic
    # overlap m_p g/k_n; τ = 1 ms ≪ 30 ms, e^-30 ≈ 1e-13: tolerance 1 %
    mat = Material(local_damping=0.7, relaxation_time=1e-3, relaxing_ratio=2.0)
    delta, _ = resting_disc(mat, device)
    mp = mat.density * math.pi * R * R * mat.thickness
    assert delta == pytest.approx(mp * G / (mat.modulus * mat.thickness), rel=0.01)


@wp.kernel
def _arm_history(k: float, rate: float, dt: float, tau: float, n_load: int, out: wp.array(dtype=float)):
    f = float(0.0)
    for s in range(out.shape[0]):
        r = rate
        if s >= n_load:
            r = 0.0
        f = maxwell_arm(f, k, r, dt, tau)
        out[s] = f


def test_maxwell_arm_exact_under_constant_rate():
    # standard linear solid arm: dF/dt = k δ' - F/τ. Constant rate v from rest:
    # F = k τ v (1 - e^(-t/τ)); then held: F decays as e^(-(t - t_1)/τ). The update is
    # exact for piecewise-constant rate, so only float32 round-off remains: 1e-4.
    k, v, tau, dt = 50.0, 1e-3, 2e-3, 1e-5
    n_load, n = 600, 1200
    out = wp.zeros(n, dtype=float, device="cpu")
    wp.launch(_arm_history, 1, inputs=[k, v, dt, tau, n_load, out], device="cpu")
    f = out.numpy()
    t = dt * np.arange(1, n + 1)
    load = k * tau * v * (1 - np.exp(-t[:n_load] / tau))
    hold = load[-1] * np.exp(-(t[n_load:] - t[n_load - 1]) / tau)
    np.testing.assert_allclose(f[:n_load], load, rtol=1e-4)
    np.testing.assert_allclose(f[n_load:], hold, rtol=1e-4, atol=1e-9 * load[-1])


def test_rolling_resistance_holds_below_its_angle(device):
    # a disc on a flat wall: the rolling moment is capped at μ_r R F_n, the gravity moment
    # about the contact is m g sin θ R with F_n = m g cos θ: it holds for tan θ < μ_r.
    # tan 25° = 0.47 < μ_r = 0.6: only the rolling spring's elastic creep remains.
    spec, down = incline_world(25.0, 0.8, rotation=True)
    spec = replace(spec, material=replace(spec.material, rolling_friction=0.6))
    a, s, w = along_slope_acceleration(spec, down, device)
    assert abs(a) < 0.01 * G
    assert abs(s[-1]) < 1e-5  # vs 1/3 g sin θ t² ≈ 2e-3 m if it rolled freely


def test_rolling_resistance_slows_rolling(device):
    # above its angle the disc rolls with the moment at its cap: m a = m g sin θ - F_f,
    # I a/R = F_f R - μ_r R m g cos θ  ⇒  a = (2/3) g (sin θ - μ_r cos θ) for a disc.
    # The fit averages the shear and rolling springs' oscillations as in the free-rolling
    # test: 2 %.
    spec, down = incline_world(25.0, 0.8, rotation=True)
    spec = replace(spec, material=replace(spec.material, rolling_friction=0.2))
    a, _, _ = along_slope_acceleration(spec, down, device)
    th = math.radians(25.0)
    assert a == pytest.approx(2 / 3 * G * (math.sin(th) - 0.2 * math.cos(th)), rel=0.02)


def test_adhesion_pulls_touching_discs_to_their_overlap(device):
    # two touching discs, no gravity: k_n δ = σ_a 2 R_r t with R_r = R/2 and k_n = E t
    # (equal radii) ⇒ δ = σ_a R/E = 100·2e-4/3.9e3 ≈ 5.1e-6 m; damped to rest: 1 %.
    mat = Material(gravity=0.0, local_damping=0.7, adhesion=100.0)
    dt = 0.1 * critical_timestep(mat, R, R)
    x = np.array([[-R, 0.0], [R - 1e-8, 0.0]])  # just touching
    spec = WorldSpec(mat, x, np.array([R, R]), lo=(-0.01, -0.01), hi=(0.01, 0.01), dt=dt)
    b = Batch([spec], device=device)
    Simulator(b).steps(int(0.02 / dt))
    xs = b.state.particle_x.numpy()
    delta = 2 * R - float(np.linalg.norm(xs[1] - xs[0]))
    assert delta == pytest.approx(100.0 * R / mat.modulus, rel=0.01)


def test_per_wall_friction_overrides_the_world(device):
    # μ_w = 0.7 would hold the block at 30° (tan 30° = 0.58); this wall's own μ = 0.2 lets it
    # slide with a = g (sin θ - 0.2 cos θ) (as the Coulomb test: 1 %). Compression sets the
    # platens' friction this way.
    spec, down = incline_world(30.0, 0.7, rotation=False)
    b = Batch([spec], device=device)
    b.control.wall_mu.assign(np.array([0.2], dtype=np.float32))
    with pytest.raises(ValueError, match="wall_friction=True"):
        Simulator(b).steps(1)  # the plain kernel would ignore it
    sim = Simulator(b, wall_friction=True)
    every, n = 20, int(0.04 / spec.dt)
    ts, ss = [], []
    for _ in range(n // every):
        sim.steps(every)
        ts.append(float(b.state.world_time.numpy()[0]))
        ss.append(float((b.state.particle_x.numpy()[0] - spec.x[0]) @ down))
    t, s = np.array(ts), np.array(ss)
    sel = t > 0.01
    a = 2 * np.polyfit(t[sel], s[sel], 2)[0]
    th = math.radians(30.0)
    assert a == pytest.approx(G * (math.sin(th) - 0.2 * math.cos(th)), rel=0.01)


def test_extension_parameters_are_checked():
    for field, value in (
        ("stiffness_exponent", 5.0),
        ("relaxation_time", -1.0),
        ("rolling_friction", -0.1),
        ("adhesion", -1.0),
    ):
        with pytest.raises(ParamError) as e:
            Material(**{field: value}).check()
        assert e.value.field == field


def test_stiffer_extensions_shorten_the_time_step():
    # the power law's tangent stiffness m (δ/δ_ref)^(m-1) at δ = 0.25 R, and a Maxwell
    # arm's extra stiffness, must enter the critical step (stiffness_ratio 4 so that the
    # normal mode, ω² = 2 k_n/m, and not the shear one, 6 k_s/m = 1.5 k_n/m, sets it; cor 1
    # so that the limit is the undamped 2/ω and scales as 1/sqrt(k))
    base = Material(stiffness_ratio=4.0, cor=1.0)
    dt0 = critical_timestep(base, R, R)
    assert critical_timestep(replace(base, stiffness_exponent=1.5), R, R) == pytest.approx(
        dt0 / math.sqrt(1.5 * 5**0.5)
    )
    assert critical_timestep(replace(base, relaxation_time=1.0, relaxing_ratio=1.0), R, R) == pytest.approx(
        dt0 / math.sqrt(2.0)
    )
