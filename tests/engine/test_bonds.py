"""Parallel bonds (engine/bonds.py) against their closed forms.

Reference (Potyondy & Cundall 2004, PFC2D's linear parallel bond): R̄ = λ̄ min(R_a, R_b),
A = 2R̄t, I = (2/3)R̄³t, k̄_n = Ē/(R_a+R_b), k̄_s = k̄_n/ratio; F̄_n = k̄_n A (d - d0),
ΔF̄_s = k̄_s A Δu_s, ΔM̄ = k̄_n I Δθ; a bond breaks for good when F̄_n/A + |M̄|R̄/I >= σ̄_c or
|F̄_s|/A >= τ̄_c.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gelsweep.engine.bonds import Bonds, bond_area
from gelsweep.engine.model import Batch, WorldSpec, bonded_timestep, critical_timestep
from gelsweep.engine.params import Material
from gelsweep.engine.solver import Simulator

E, T, R, RHO = 3.9e3, 1.0, 2e-4, 1140.0
GAP = 1e-3 * R  # grains placed just touching: float32 rounding may leave a gap of an ulp


def _material(**kw):
    base = dict(modulus=E, gravity=0.0, cor=1.0, local_damping=0.0, friction=0.0, wall_friction=0.0, rotation=False)
    base.update(kw)
    return Material(**base)


def _pair(mat, bonds, v=(0.0, 0.0), w=(0.0, 0.0), dt=None):
    """Two equal discs side by side on x, just touching, bonded at the first step."""
    x = np.array([[-R, 0.0], [R, 0.0]])
    L = 40 * R
    if dt is None:
        dt = 0.01 * bonded_timestep(mat, bonds, R, R)
    return WorldSpec(
        mat,
        x,
        np.full(2, R),
        lo=(-L, -L),
        hi=(L, L),
        dt=dt,
        v=np.array([[-v[0], 0.0], [v[0], 0.0]]) if v[0] else None,
        w=np.array(w),
        bonds=bonds,
        bond_at_start=True,
    )


def _track(b, sim, steps):
    """Run one step at a time: positions and spins before each step, and the lower copy's intact flag after it."""
    xs, ws, intact = [], [], []
    for _ in range(steps):
        xs.append(b.state.particle_x.numpy().astype(float))
        ws.append(b.state.particle_w.numpy().astype(float))
        sim.steps(1)
        intact.append(int(b.bonds.intact.numpy()[0]))
    return np.array(xs), np.array(ws), np.array(intact)


def test_one_bond_in_tension_oscillates_at_its_stiffness_and_breaks_at_its_strength(device):
    # two discs pulled apart at relative speed u = 2v, rotation off: the bond alone acts (the
    # contact is open), a spring k_b = k̄_n A = Ē/(2R)·2Rt = Ē t on the reduced mass m/2, so
    # the stretch is s(t) = (u/ω) sin(ωt), ω = sqrt(2 k_b/m), until k_b s = σ̄_c A. The
    # energy m v² must exceed ½ k_b s_c² for it to get there: v = 1.5 times that.
    sig_c = 100.0
    bonds = Bonds(modulus=E, tensile_strength=sig_c, shear_strength=1e9, gap=GAP)
    mat = _material()
    _, area, _ = bond_area(R, R, 1.0, T)
    kb = E / (2 * R) * area
    m = RHO * math.pi * R * R * T
    s_c = sig_c * area / kb
    v = 1.5 * math.sqrt(0.5 * kb * s_c**2 / m)
    spec = _pair(mat, bonds, v=(v, 0.0))
    b = Batch([spec], device=device)
    sim = Simulator(b)
    omega = math.sqrt(2 * kb / m)
    steps = int(1.2 * math.asin(1 / 1.5) / omega / spec.dt) + 10  # the break comes at ωt = asin(s_c ω/u)
    xs, _, intact = _track(b, sim, steps)
    assert intact[0] == 1 and intact[-1] == 0, "the bond formed and broke"
    k = int(np.argmax(intact == 0))  # the step it broke in: evaluated at the positions before it
    d0 = float(b.bonds.rest.numpy()[0])
    stretch = np.linalg.norm(xs[:, 1] - xs[:, 0], axis=1) - d0
    force_at_break = kb * stretch[k]
    # load step tolerance: between two evaluations the stretch grows by at most u dt (the
    # bond only slows the grains), so the first evaluation at or above σ̄_c A overshoots by at
    # most k_b u dt; float32 centres (ulp 2.4e-11 m at 4e-4 m) add ~2e-6 of s_c
    strength = sig_c * area
    step_tol = kb * 2 * v * spec.dt
    assert strength <= force_at_break <= strength + step_tol + 1e-5 * strength
    assert kb * stretch[k - 1] < strength
    # before the break, the stretch follows the undamped oscillation; the leapfrog's phase
    # error at ω dt (here ~1e-3) over the run is (ω dt)²ω t/24, far below 1e-4, and float32
    # positions hold 2e-6 of s_c: 1 % of the amplitude bounds both with room
    t = np.arange(k) * spec.dt
    expected = (2 * v / omega) * np.sin(omega * t)
    assert np.max(np.abs(stretch[:k] - expected)) < 1e-2 * (2 * v / omega)
    assert int(b.bonds.world_broken.numpy()[0]) == 1
    assert int(b.bonds.world_formed.numpy()[0]) == 1
    # broken for good: the grains fly apart at a constant speed, no force between them
    sim.steps(200)
    vv = b.state.particle_v.numpy()
    assert vv[1, 0] - vv[0, 0] > 0 and abs(float(b.state.particle_f.numpy()[1, 0])) == 0.0
    assert int(b.bonds.intact.numpy()[0]) == 0


def test_bond_in_bending_breaks_at_its_moment(device):
    # spins -ω and +ω on two equal discs: the surface points move alike (ωR - ωR), so no shear
    # slip, and the bond bends at 2ω: M = k̄_n I Σ(w_b - w_a)dt, σ = |M| R̄/I. It breaks at
    # M_c = σ̄_c I/R̄, to within one step's increment k̄_n I·2ω dt. λ̄ = 0.8 checks R̄.
    sig_c = 100.0
    lam = 0.8
    bonds = Bonds(modulus=E, tensile_strength=sig_c, shear_strength=1e9, radius_factor=lam, gap=GAP)
    mat = _material(rotation=True)
    rbar, _, inertia = bond_area(R, R, lam, T)
    kr = E / (2 * R) * inertia
    i_disc = 0.5 * RHO * math.pi * R**2 * T * R**2
    m_c = sig_c * inertia / rbar
    # energy: ½ (I/2)(2ω)² = I ω² against ½ k_r θ_c², θ_c = M_c/k_r; 1.5 times that speed
    omega = 1.5 * math.sqrt(0.5 * m_c**2 / kr / i_disc)
    spec = _pair(mat, bonds, w=(-omega, omega))
    b = Batch([spec], device=device)
    sim = Simulator(b)
    steps = int(1.2 * math.asin(1 / 1.5) / math.sqrt(2 * kr / i_disc) / spec.dt) + 10
    _, ws, intact = _track(b, sim, steps)
    assert intact[-1] == 0
    k = int(np.argmax(intact == 0))
    moments = np.cumsum(kr * (ws[:, 1] - ws[:, 0]) * spec.dt)
    step_tol = kr * 2 * omega * spec.dt
    assert m_c <= moments[k] <= m_c + step_tol + 1e-4 * m_c  # 1e-4: the device sums in float32
    assert moments[k - 1] < m_c


def _chain(n, bonds, speed, dt, mat):
    """n equal discs stacked on a fixed floor under a platen moving down at ``speed`` [m/s], just touching."""
    ys = R + 2 * R * np.arange(n)
    top = ys[-1] + R
    L = 4 * R
    walls = np.array([[-L, 0.0, L, 0.0], [L, top, -L, top]])
    return WorldSpec(
        mat,
        np.column_stack([np.zeros(n), ys]),
        np.full(n, R),
        lo=(-2 * L, -2 * L),
        hi=(2 * L, top + 2 * L),
        dt=dt,
        walls=walls,
        wall_v=np.array([[0.0, 0.0], [0.0, -speed]]),
        bonds=bonds,
        bond_at_start=True,
    )


@pytest.mark.parametrize("bonded", [True, False])
def test_compressed_chain_has_the_series_stiffness(device, bonded):
    # a column of n discs between floor and platen: the two wall contacts (k_w = E t, the
    # deformability law's mirror pair) in series with n-1 grain pairs, each a contact k_c = E t
    # in parallel with its bond k_b = Ē λ̄ t (walls carry no bonds):
    #     1/k = 2/k_w + (n-1)/(k_c + k_b);  n = 3, Ē = E/2: k = E t/(2 + 2/1.5) = 0.3 E t
    # (without bonds, E t/4). The platen force over its travel is k once the chain is loaded.
    n = 3
    ebar = 0.5 * E
    bonds = Bonds(modulus=ebar, tensile_strength=1e9, shear_strength=1e9, gap=GAP) if bonded else None
    mat = _material(local_damping=0.7, cor=0.5)
    dt = 0.2 * (bonded_timestep(mat, bonds, R, R) if bonded else critical_timestep(mat, R, R))
    steps = 20000
    travel = 0.1 * R
    speed = travel / (steps * dt)
    spec = _chain(n, bonds, speed, dt, mat)
    b = Batch([spec], device=device)
    sim = Simulator(b)
    every = 500
    D, F = [], []
    for _ in range(steps // every):
        sim.steps(every)
        F.append(float(b.state.wall_f.numpy()[1, 1]))
        D.append(float(b.state.world_time.numpy()[0]) * speed)
    D, F = np.array(D), np.array(F)
    k_c = E * T
    k_b = ebar * T if bonded else 0.0
    expected = 1.0 / (2.0 / (E * T) + (n - 1) / (k_c + k_b))
    if bonded:
        assert int(b.bonds.world_formed.numpy()[0]) == n - 1
    # secant slope over the second half. Quasi-static error: the contacts' dashpots carry
    # η v (η = 2β sqrt(m_c k) per contact, v <= the platen speed), ~1e-6 of the spring
    # force here; the start-up oscillation, damped by local damping over ~100 periods, is
    # gone. The rest is float32 (positions to 2e-8 R against a travel of 0.05 R): 1e-3.
    sel = D >= 0.5 * D[-1]
    slope = np.polyfit(D[sel], F[sel], 1)[0]
    assert slope == pytest.approx(expected, rel=1e-3)


def test_bonded_world_alone_and_in_a_batch_is_bit_identical():
    # bonds live in their grains' rows and are advanced without float atomics: a bonded world
    # gives the same bits alone and beside an unbonded world and one with other bonds
    bonds = Bonds(modulus=E, tensile_strength=60.0, shear_strength=60.0, gap=GAP)
    mat = _material(rotation=True, local_damping=0.3)

    def make(b, v):
        s = _pair(mat, b, v=(v, 0.0), w=(3.0, -1.0), dt=1e-6)
        return s

    alone = Batch([make(bonds, 0.02)], device="cpu")
    sa = Simulator(alone)
    sa.steps(3000)
    mates = [make(None, 0.01), make(bonds, 0.02), make(Bonds(modulus=2 * E, tensile_strength=30.0, gap=GAP), 0.03)]
    batch = Batch(mates, device="cpu")
    sb = Simulator(batch)
    sb.steps(3000)
    assert np.array_equal(alone.state.particle_x.numpy(), batch.state.particle_x.numpy()[2:4])
    assert np.array_equal(alone.state.particle_w.numpy(), batch.state.particle_w.numpy()[2:4])
    assert int(alone.bonds.world_broken.numpy()[0]) == int(batch.bonds.world_broken.numpy()[1])


def test_no_bonds_no_bond_arrays():
    mat = _material()
    spec = _pair(mat, None, dt=1e-6)
    assert Batch([spec], device="cpu").bonds is None


def _tiny_cases(**over):
    from gelsweep.engine import scenarios
    from gelsweep.engine.scenarios import Case

    sc = scenarios.get("compression")
    tiny = dict(width=4e-3, height=3e-3, platen_speed=2e-3, max_strain=0.1, strain_increment=2e-3, mode="unconfined")
    tiny.update(over)
    return sc, lambda cid, seed, **more: Case(cid, sc.validate({**tiny, **more}), seed)


BONDED = dict(bond_modulus=3.9e3, bond_tensile_strength=100.0, bond_shear_strength=100.0)


def test_an_unconfined_bonded_specimen_has_a_peak_and_softens_as_its_bonds_break():
    # without bonds an unconfined specimen has no strength of its own: it spreads under the
    # platen. Bonded at the end of genesis it carries load to a peak (its UCS), then its bonds
    # break and the stress falls: bonds_broken is flat before the peak's neighbourhood and
    # rises after it. A CPU-sized specimen (~60 discs) at a fast platen: the point is the
    # peak, not quasi-statics
    sc, case = _tiny_cases()
    bonded, loose = sc.run([case("b", 1, **BONDED), case("u", 1)], device="cpu")
    assert bonded.status == "done", bonded.error
    m = bonded.metrics
    s = np.array(bonded.series["stress_strain"]["stress_Pa"])
    e = np.array(bonded.series["stress_strain"]["strain"])
    nb = np.array(bonded.series["stress_strain"]["bonds_broken"])
    # the failure: the first peak above twice the seating stress that the curve later falls
    # below 80 % of (here the specimen fails, is compacted again and fails once more)
    soft = [k for k in range(len(s) - 1) if s[k] > 2 * s[0] and s[k + 1 :].min() < 0.8 * s[k]]
    assert soft, "the curve softens"
    drop = soft[0] + int(np.argmax(s[soft[0] :] < 0.8 * s[soft[0]]))
    peak = soft[0] + int(np.argmax(s[soft[0] : drop]))
    assert m["failure_stress_Pa"] == pytest.approx(s[peak]) and m["failure_strain"] == pytest.approx(e[peak])
    assert m["peak_stress_Pa"] >= m["failure_stress_Pa"] > 2 * s[0]  # it carried load well above the seating stress
    assert m["bonds_formed"] > 50 and 0 < m["bonds_broken"] <= m["bonds_formed"]
    assert nb[-1] == m["bonds_broken"] and np.all(np.diff(nb) >= 0)
    # bonds break at the failure: few before the peak (at most 2 % of them), many more by the
    # drop (the stress falls as they break), and more after it
    assert nb[peak] <= 0.02 * m["bonds_formed"] and nb[drop] - nb[peak] >= 5 and nb[-1] > nb[drop]
    assert "bonds_broken" not in loose.metrics and "bonds_broken" not in loose.series.get("stress_strain", {})


def test_a_bonded_specimen_alone_and_in_a_batch_is_bit_identical():
    sc, case = _tiny_cases(max_strain=0.05)
    target = case("t", 3, **BONDED)
    mates = [case("m0", 4), case("m1", 5, **{**BONDED, "bond_tensile_strength": 50.0}), case("m2", 6, cor=0.5)]
    (alone,) = sc.run([target], device="cpu")
    batch = {r.id: r for r in sc.run([mates[0], target, mates[1], mates[2]], device="cpu")}
    assert alone.status == "done" and batch["t"].status == "done", (alone.error, batch["t"].error)
    for key in ("strain", "stress_Pa", "bonds_broken"):
        np.testing.assert_array_equal(
            np.array(alone.series["stress_strain"][key]), np.array(batch["t"].series["stress_strain"][key])
        )
    assert alone.metrics["bonds_formed"] == batch["t"].metrics["bonds_formed"]


def test_curves_csv_carries_bonds_broken_beside_the_stress(tmp_path):
    # the CLI's curves.csv: the declared columns, then a column some cases add (blank for the rest)
    from gelsweep.engine import scenarios
    from gelsweep.engine.cli import write_outputs
    from gelsweep.engine.scenarios.base import CaseResult

    sc = scenarios.get("compression")
    p = sc.validate({})
    curve = {"strain": [0.0, 0.01], "stress_Pa": [1.0, 2.0]}
    results = [
        CaseResult("0000", p, 0, "done", None, {}, {"stress_strain": {**curve, "bonds_broken": [0, 3]}}),
        CaseResult("0001", p, 0, "done", None, {}, {"stress_strain": dict(curve)}),
    ]
    write_outputs(sc, results, tmp_path, [])
    lines = (tmp_path / "curves.csv").read_text().splitlines()
    assert lines == [
        "case_id,strain,stress_Pa,bonds_broken",
        "0000,0.0,1.0,0",
        "0000,0.01,2.0,3",
        "0001,0.0,1.0,",
        "0001,0.01,2.0,",
    ]


def test_failure_is_the_largest_peak_the_curve_softens_from():
    # a seating blip (18 Pa, under twice the 15 Pa the curve starts at: a grain of the rough
    # top breaks off), the real peak, then debris compacted past it at the end: the failure is
    # the real peak; no softening, no failure
    from gelsweep.engine.scenarios.compression import bond_metrics

    e = np.linspace(0.0, 0.1, 11)
    s = np.array([15.0, 18.0, 0.0, 10.0, 40.0, 60.0, 20.0, 10.0, 30.0, 70.0, 80.0])
    m = bond_metrics(e, s, 10, 4)
    assert m["failure_stress_Pa"] == 60.0 and m["failure_strain"] == pytest.approx(0.05)
    assert m["bonds_broken_fraction"] == 0.4
    assert np.isnan(bond_metrics(e, np.linspace(1.0, 2.0, 11), 10, 0)["failure_strain"])
