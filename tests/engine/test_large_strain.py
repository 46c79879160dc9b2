"""contact_law=tatara: Tatara's large-compression law against its closed form, in the engine.

Reference (engine/large_strain.py, docs/large-strain.md): per pole of a sphere between
rigid plates, w(F) = a²/R - F(1+ν)/(2πE)[2(1-ν)/sqrt(a²+4R²) + 4R²/(a²+4R²)^(3/2)],
a³ = 3(1-ν²)FR/(4E); a pair contact carries one pole approach of each grain, a wall contact
one of its grain; a disc of thickness t carries t/(R_a+R_b) (t/(2R) on a wall) spheres' force.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import warp as wp
from dem_helpers import run_free

from gelsweep.engine.contact_tatara import tatara_contact
from gelsweep.engine.large_strain import (
    TATARA_OVERLAP_LIMIT,
    TATARA_STEP_OVERLAP,
    tatara_force,
    tatara_overlap,
    tatara_peak_stiffness,
)
from gelsweep.engine.model import Batch, WorldSpec, critical_timestep
from gelsweep.engine.params import Material, ParamError
from gelsweep.engine.solver import Simulator

E, NU, T = 3.9e3, 0.5, 1.0


def test_host_closed_form_is_hertz_at_small_load_and_stiffer_beyond():
    # Hertz between two equal spheres: F = (4/3) E* sqrt(R/2) δ^(3/2), E* = E/(2(1-ν²)); the
    # Boussinesq correction is O(a/R) relative, so at δ = 1e-4 R they agree to ~1e-2 · 1e-2
    R = 2e-4
    d = 1e-4 * R
    f, _ = tatara_force(d, R, R, E, NU, 2 * R)  # t = 2R: the sphere force itself
    hertz = 4 / 3 * E / (2 * (1 - NU**2)) * math.sqrt(R / 2) * d**1.5
    assert f == pytest.approx(hertz, rel=2e-3)
    # at 50 % compression of each grain (δ = R) Tatara carries more than Hertz
    f50, _ = tatara_force(R, R, R, E, NU, 2 * R)
    assert f50 > 1.3 * 4 / 3 * E / (2 * (1 - NU**2)) * math.sqrt(R / 2) * R**1.5
    # the inverse and the tangent are consistent: d F/d δ by central differences
    for rb in (R, 0.7 * R, None):
        f, k = tatara_force(0.4 * R, R, rb, E, NU, T)
        assert tatara_overlap(f, R, rb, E, NU, T) == pytest.approx(0.4 * R, rel=1e-9)
        h = 1e-6 * R
        num = (tatara_force(0.4 * R + h, R, rb, E, NU, T)[0] - tatara_force(0.4 * R - h, R, rb, E, NU, T)[0]) / (2 * h)
        assert k == pytest.approx(num, rel=1e-5)


def _chain(radii, speed, dt, alpha=0.7):
    """Discs stacked on a fixed floor under a platen moving down at ``speed`` [m/s], just touching."""
    mat = Material(
        modulus=E,
        poisson_ratio=NU,
        contact_law="tatara",
        gravity=0.0,
        cor=1.0,
        local_damping=alpha,
        friction=0.0,
        wall_friction=0.0,
        rotation=False,
    )
    radii = np.asarray(radii, float)
    ys = np.cumsum(np.concatenate([[0.0], radii[:-1] + radii[1:]])) + radii[0]
    top = ys[-1] + radii[-1]
    L = 4 * radii.max()
    walls = np.array([[-L, 0.0, L, 0.0], [L, top, -L, top]])
    x = np.column_stack([np.zeros(len(radii)), ys])
    spec = WorldSpec(
        mat,
        x,
        radii,
        lo=(-2 * L, -2 * L),
        hi=(2 * L, top + 2 * L),
        dt=dt,
        walls=walls,
        wall_v=np.array([[0.0, 0.0], [0.0, -speed]]),
    )
    return mat, spec, top


@pytest.mark.parametrize("radii", [(2e-4, 2e-4), (2e-4, 1.4e-4)])
def test_two_grains_to_half_compression_follow_the_closed_form(device, radii):
    # two grains between a fixed floor and a platen: one force F passes wall, pair and wall
    # contact, so the platen travel from touching is D(F) = w_a(F) + δ_ab(F) + w_b(F), each
    # from the closed form. Driven to 50 % compression of the smaller grain.
    ra, rb = radii
    mat = Material(modulus=E, poisson_ratio=NU, contact_law="tatara", cor=1.0, rotation=False)
    dt = 0.2 * critical_timestep(mat, min(radii), max(radii), frictionless=True)

    def travel(F):
        return (
            tatara_overlap(F, ra, None, E, NU, T)
            + tatara_overlap(F, ra, rb, E, NU, T)
            + tatara_overlap(F, rb, None, E, NU, T)
        )

    f_end = tatara_force(0.5 * rb, rb, None, E, NU, T)[0]  # the smaller grain's wall pole at R/2: 50 % compression
    d_end = travel(f_end)
    steps = 20000
    speed = d_end / (steps * dt)
    _, spec, _ = _chain(radii, speed, dt)
    b = Batch([spec], device=device)
    sim = Simulator(b)
    every = 500
    D, F = [], []
    for _ in range(steps // every):
        sim.steps(every)
        F.append(float(b.state.wall_f.numpy()[1, 1]))  # the particles push the platen up (+y): the load
        D.append(float(b.state.world_time.numpy()[0]) * speed)
    D, F = np.array(D), np.array(F)
    assert b.state.world_status.numpy()[0] == 0
    # quasi-static error: the first touch leaves an oscillation of the chain, damped by local
    # damping, of amplitude at most 2v/ω (a grain hit by a wall at v leaves at <= 2v), ω the
    # chain's slowest mode, bounded below by its three contacts in series on the heavier
    # grain, evaluated at the first load compared (the law stiffens, so ω only grows). A
    # travel error 2v/ω is a force error k_series·2v/ω/F. Loading lasts 2e4 steps against a
    # period of ~1e2, so the grains' inertia (~m v²/D) is ~1e-8 of the load.
    sel = D >= 0.25 * min(radii)
    f0 = F[sel][0]
    k_series = 1.0 / sum(
        1.0 / tatara_force(tatara_overlap(f0, *c, E, NU, T), *c, E, NU, T)[1]
        for c in ((ra, None), (ra, rb), (rb, None))
    )
    m_max = mat.density * math.pi * max(radii) ** 2 * T
    omega = math.sqrt(k_series / m_max)
    tol = max(k_series * 2 * speed / omega / f0, 2e-3)  # 2e-3: float32 positions and the device's Newton iteration
    expected = np.array([tatara_force_for_travel(d, travel, f_end * 1.5) for d in D[sel]])
    err = np.max(np.abs(F[sel] / expected - 1))
    assert err < tol
    assert D[-1] == pytest.approx(d_end, rel=1e-3)  # it did reach 50 %


def tatara_force_for_travel(d, travel, f_hi):
    lo, hi = 0.0, f_hi
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if travel(mid) < d:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _squeezed(mat, dt, w0, kick):
    R = 2e-4
    g = R - w0
    L = 10 * R
    walls = np.array([[-g, -L, -g, L], [g, L, g, -L]])
    v = np.array([[kick, 0.0]])
    return WorldSpec(mat, np.zeros((1, 2)), np.array([R]), lo=(-L, -L), hi=(L, L), dt=dt, walls=walls, v=v)


@wp.kernel
def _device_tatara(d: wp.array(dtype=float), ra: float, rb: float, wall: int, out: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    out[i] = tatara_contact(d[i], ra, rb, wall, E, NU, T)


@pytest.mark.parametrize("ratio,wall,limit", [(1.0, 0, 1.4), (0.6, 0, 1.4), (0.25, 0, 1.4), (1.0, 1, 0.7)])
def test_device_newton_solve_reaches_float32_precision(ratio, wall, limit):
    # the device's contact radius (NEWTON_STEPS from Hertz's a) against the host's float64
    # solution, F and dF/dδ, over the law's range (pairs to 1.4 R_min, walls to 0.7 R).
    # Tolerance 2e-6: a few float32 ulps (6e-8 each) through ~10 operations; 5.3e-7 measured
    R = 2e-4
    rb = ratio * R
    x = (np.linspace(0.001, limit, 200) * (R if wall else rb)).astype(np.float32)
    out = wp.zeros(len(x), dtype=wp.vec3, device="cpu")
    wp.launch(_device_tatara, len(x), inputs=[wp.array(x, dtype=float, device="cpu"), R, rb, wall, out], device="cpu")
    got = out.numpy()
    ref = np.array([tatara_force(float(d), R, None if wall else rb, E, NU, T) for d in x])
    np.testing.assert_allclose(got[:, 0], ref[:, 0], rtol=2e-6)
    np.testing.assert_allclose(got[:, 1], ref[:, 1], rtol=2e-6)


def test_time_step_covers_the_stiffening_at_the_overlap_limit(device):
    # a disc squeezed between two walls just under the time step's overlap (grain compression
    # 0.58, the step's 0.6; the failure limit is 0.7), kicked, undamped: a linear oscillator of ω² = 2 k_t/m, k_t the law's
    # tangent there. The tatara step bounds it (ω dt < 2 at 0.9 of the limit); the step the
    # linear law would take (k_n = E t) does not, since k_t ≈ 2.2 E t at this compression
    R = 2e-4
    w0 = 0.58 * R
    mat = Material(
        modulus=E,
        poisson_ratio=NU,
        contact_law="tatara",
        gravity=0.0,
        local_damping=0.0,
        cor=1.0,
        friction=0.0,
        wall_friction=0.0,
        stiffness_ratio=4.0,
    )
    lin = Material(modulus=E, gravity=0.0, local_damping=0.0, cor=1.0, stiffness_ratio=4.0)
    m = mat.density * math.pi * R * R * T
    kt = tatara_force(w0, R, None, E, NU, T)[1]
    omega = math.sqrt(2 * kt / m)
    dt_tat = 0.9 * critical_timestep(mat, R, R, frictionless=True)
    dt_lin = 0.9 * critical_timestep(lin, R, R, frictionless=True)
    assert omega * dt_tat < 2.0 < omega * dt_lin
    amp = 1e-3 * w0
    kick = amp * omega
    _, x, v, _, b, _ = run_free([_squeezed(mat, dt, w0, kick) for dt in (dt_tat, dt_lin)], 400, 1, device=device)
    xs = np.nan_to_num(np.abs(x[:, :, 0]), nan=np.inf)
    # energy bound of the stable leapfrog: amplitude at most kick/ω / sqrt(1 - (ω dt)²/4),
    # 1/sqrt(1 - 0.81·k_t/k_peak) < 3 here; 5× bounds it with the nonlinearity's small drift
    assert xs[:, 0].max() < 5 * amp
    # energy of the oscillation, ½ m v² + ½ (2 k_t) x², stays at its start within the
    # leapfrog's O((ω dt)²) modified-energy swing (< 80 % at ω dt ≈ 1.8)
    e = 0.5 * m * v[:, 0, 0] ** 2 + kt * x[:, 0, 0] ** 2
    assert e.max() < 1.8 * e[:10].max()
    # the linear law's step: the amplitude grows without bound (or the world fails)
    assert xs[:, 1].max() > 100 * amp or b.state.world_status.numpy()[1] != 0


def test_peak_stiffness_is_the_wall_tangent_at_half_the_limit():
    # the bound's stiffness: a wall contact at 0.6 R is the stiffest the time step allows for
    # (contacts past it, to the failure limit's 0.7 R, are at most 1.13 times as stiff)
    r = 1.6e-4
    k = tatara_peak_stiffness(E, NU, T, r, 2.4e-4)
    assert k == pytest.approx(tatara_force(0.5 * TATARA_STEP_OVERLAP * r, r, None, E, NU, T)[1], rel=1e-12)
    k_limit = tatara_force(0.5 * TATARA_OVERLAP_LIMIT * r, r, None, E, NU, T)[1]
    assert 1.0 < k_limit / k < 1.14
    assert k > 2 * E * T  # ≈ 2.24 E t: the tatara step is ~0.67 of the linear law's


def test_contact_law_validation():
    with pytest.raises(ParamError, match="contact_law"):
        Material(contact_law="hertz").check()
    with pytest.raises(ParamError, match="poisson_ratio"):
        Material(contact_law="tatara", poisson_ratio=0.6).check()
    with pytest.raises(ParamError, match="stiffness_exponent"):
        Material(contact_law="tatara", stiffness_exponent=1.5).check()
    assert Material().overlap_limit == 0.5 and Material(contact_law="tatara").overlap_limit == TATARA_OVERLAP_LIMIT


def test_linear_runaway_message_names_the_large_deformation_law():
    from gelsweep.engine.model import FAIL_REASONS

    assert "contact_law=tatara" in FAIL_REASONS[2]


def test_tatara_and_linear_cases_are_batch_invariant():
    # a tatara mate compiles the law into the batch's (extended) contact kernel: a linear
    # case must come out of it bit-identical to its run alone (plain kernel), and a tatara
    # case alike alone and among linear and tatara mates (CPU: bit-identical)
    from gelsweep.engine import scenarios
    from gelsweep.engine.scenarios import Case

    sc = scenarios.get("compression")
    tiny = dict(width=4e-3, height=3e-3, platen_speed=2e-3, max_strain=0.03, strain_increment=2e-3)

    def case(cid, seed, **over):
        return Case(cid, sc.validate({**tiny, **over}), seed)

    lin = case("lin", 1, friction=0.2)
    tat = case("tat", 2, contact_law="tatara", friction=0.2)
    mates = [
        case("m0", 5, contact_law="tatara", modulus=6e3),
        case("m1", 6, cor=0.5),
        case("m2", 7, contact_law="tatara", poisson_ratio=0.3),
    ]
    alone = {r.id: r for r in sc.run([lin], device="cpu") + sc.run([tat], device="cpu")}
    batch = {r.id: r for r in sc.run([mates[0], lin, mates[1], tat, mates[2]], device="cpu")}
    assert all(r.status == "done" for r in batch.values()), [r.error for r in batch.values()]
    for cid in ("lin", "tat"):
        a, b = alone[cid], batch[cid]
        assert a.status == "done", a.error
        for key in ("strain", "stress_Pa"):
            np.testing.assert_array_equal(
                np.array(a.series["stress_strain"][key]), np.array(b.series["stress_strain"][key])
            )
        assert a.metrics["steps"] == b.metrics["steps"]
    # the two laws differ (the test could not pass by ignoring contact_law)
    assert alone["tat"].metrics["dt_s"] < alone["lin"].metrics["dt_s"]


def test_contact_force_sampling_reports_the_tatara_force(device):
    # the extrusion's contact-force statistics recompute forces from positions: under
    # contact_law=tatara they must be the law's force, not k_n δ (which is ~2.8× it at
    # δ = 0.3 R). One pair, a vanishing step (rows built, positions kept to float32)
    import warp as wp

    from gelsweep.engine.kernels.sampling import ContactSampler

    R = 2e-4
    d = 0.3 * R
    x = np.array([[0.0, 0.0], [2 * R - d, 0.0]])
    mat = Material(modulus=E, poisson_ratio=NU, contact_law="tatara", gravity=0.0, friction=0.0)
    spec = WorldSpec(mat, x, np.full(2, R), lo=(-10 * R, -10 * R), hi=(12 * R, 10 * R), dt=1e-15)
    b = Batch([spec], device=device)
    Simulator(b).step()
    box = np.array([[[-10 * R, -10 * R, 12 * R, 10 * R]]])
    s = ContactSampler(b, box, 1, [((-10 * R, -10 * R), (12 * R, 10 * R), (2, 2))], np.zeros(1, np.int32))
    s.launch(wp.array(np.zeros(1, np.int32), dtype=int, device=device))
    rs, _ = s.read()
    # float32 positions give δ to ~1e-7·2R/0.3R relative; F ∝ δ^~1.3 there: 1e-4 covers it
    assert rs[0, 0, 0, 1] == 1.0
    assert rs[0, 0, 0, 0] == pytest.approx(tatara_force(d, R, R, E, NU, T)[0], rel=1e-4)


@pytest.mark.parametrize("w0, fails", [(0.55, False), (0.66, False), (0.72, True)])
def test_a_tatara_world_fails_past_its_own_limit_with_its_own_reason(device, w0, fails):
    # a disc pressed 0.72 R into each of two walls is past the wall limit (0.7 R, 70 %
    # compression of the grain); at 0.55 R and 0.66 R it is inside it, where the linear law
    # (0.5 R) would already have failed
    R = 2e-4
    mat = Material(modulus=E, contact_law="tatara", gravity=0.0)
    spec = _squeezed(mat, 0.2 * critical_timestep(mat, R, R), w0 * R, 0.0)
    _, _, _, _, b, sim = run_free([spec], 10, 10, device=device)
    reason = sim.failure_reasons()[0]
    if fails:
        assert reason is not None and "tatara law's limit" in reason and "switch" not in reason
    else:
        assert b.state.world_status.numpy()[0] == 0 and b.state.world_fail.numpy()[0] == 0  # still running, no failure


def test_a_confined_specimen_compresses_to_half_strain_under_tatara_and_not_linear():
    # the failure: the linear law's contacts pass half a radius of overlap and the
    # world fails part-way; under tatara the same specimen reaches 0.5 strain, stiffening
    # (a J-shaped curve: the secant modulus at 0.5 above that at 0.1) and within its limit.
    # A CPU-sized specimen (~60 discs) at a fast platen: the point is the overlap, not
    # quasi-statics
    from gelsweep.engine import scenarios
    from gelsweep.engine.scenarios import Case

    sc = scenarios.get("compression")
    tiny = dict(width=4e-3, height=3e-3, platen_speed=2e-3, max_strain=0.5, strain_increment=1e-2)
    lin, tat = sc.run(
        [Case("lin", sc.validate(tiny), 1), Case("tat", sc.validate({**tiny, "contact_law": "tatara"}), 1)],
        device="cpu",
    )
    assert lin.status == "failed" and "runaway overlap" in lin.error and "contact_law=tatara" in lin.error
    assert lin.metrics["failed_at_strain"] < 0.5
    assert tat.status == "done", tat.error
    e = np.array(tat.series["stress_strain"]["strain"])
    s = np.array(tat.series["stress_strain"]["stress_Pa"])
    assert e[-1] >= 0.5
    s10, s50 = s[np.argmin(abs(e - 0.1))], s[-1]
    assert s50 / e[-1] > 2 * s10 / 0.1
    assert tat.metrics["max_overlap"] < TATARA_OVERLAP_LIMIT
