"""Scenario ``periodic``: the periodic cell against closed forms, its servo, batch invariance
and a mechanism's direction (docs/periodic-cell.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gelsweep.engine import scenarios
from gelsweep.engine.scenarios import Case
from gelsweep.engine.scenarios import periodic as P

SC = scenarios.get("periodic")
R = 0.2e-3  # disc radius [m]
E = 3.9e3  # contact modulus [Pa]; the deformability law's k_n = E t for equal discs


def params(**kw):
    return SC.validate({"modulus": E, **kw})


def layout_batch(layouts, **kw):
    """A batch of hand-placed worlds (no genesis), tested as placed."""
    worlds = [P.PeriodicWorld(Case(f"w{k}", params(**kw), 0), lay) for k, lay in enumerate(layouts)]
    return P.PeriodicBatch(worlds, "cpu")


def test_pair_across_the_boundary_is_a_pair_inside():
    # two discs of radius R at centre distance d = 2R - δ: F = k_n δ, k_n = E t (deformability
    # law, equal radii), whether the pair meets across the cell's edge or inside it; float32
    # distance carries ~6e-8·2R of error, 1e-5 of δ = 0.01 R: the forces agree to 1e-4
    L = 12 * R
    delta = 0.01 * R
    d = 2 * R - delta
    across = P.Layout(np.array([[0.25 * R, 6 * R], [0.25 * R - d + L, 6 * R]]) / L, np.full(2, R), (L, L, 0.0))
    inside = P.Layout(np.array([[5 * R, 6 * R], [5 * R + d, 6 * R]]) / L, np.full(2, R), (L, L, 0.0))
    pb = layout_batch([across, inside], friction=0.0)
    pb.step()
    f = pb.particle_f.numpy()
    kn_delta = E * 1.0 * delta
    # across: b's image lies at -x from a, so a is pushed to +x; inside: b lies at +x
    np.testing.assert_allclose(f[0], [kn_delta, 0.0], rtol=1e-4, atol=1e-9 * kn_delta)
    np.testing.assert_allclose(f[1], [-kn_delta, 0.0], rtol=1e-4, atol=1e-9 * kn_delta)
    np.testing.assert_allclose(f[2], [-kn_delta, 0.0], rtol=1e-4, atol=1e-9 * kn_delta)
    np.testing.assert_allclose(f[3], [kn_delta, 0.0], rtol=1e-4, atol=1e-9 * kn_delta)
    # σ_xx = f l/(A t) for the one contact; nothing else
    s = pb.world_stress.numpy()
    for k in range(2):
        np.testing.assert_allclose(s[k][0, 0], kn_delta * d / (L * L * 1.0), rtol=1e-4)
        assert abs(s[k][1, 1]) < 1e-6 * s[k][0, 0] and abs(s[k][0, 1]) < 1e-6 * s[k][0, 0]


def hexagonal(nx: int, ny: int, a: float) -> P.Layout:
    """Triangular lattice of spacing ``a`` with rows along x (contacts at 0°, 60°, 120°)."""
    rows = np.arange(ny)
    x = (np.arange(nx)[None, :] + 0.5 * (rows[:, None] % 2)) * a
    y = np.repeat(rows[:, None] * a * math.sqrt(3) / 2, nx, axis=1)
    lx, ly = nx * a, ny * a * math.sqrt(3) / 2
    s = np.column_stack([(x.ravel() + 0.1 * a) / lx, (y.ravel() + 0.1 * a) / ly])
    return P.Layout(s, np.full(nx * ny, R), (lx, ly, 0.0))


@pytest.mark.parametrize("loading", ["oedometric", "biaxial", "shear"])
def test_hexagonal_lattice_elastic_constants(loading):
    # Triangular lattice of equal discs, spacing a, nearest-neighbour normal springs k, disc
    # thickness t. Per disc: area A_p = (√3/2) a², three contacts (directions n at 0°, 60°,
    # 120°). An affine strain ε (compression positive) shortens a contact by a n·ε·n, so with
    # σ = (1/(A t)) Σ f ⊗ l: Δσ_ij = (k a²/(A_p t)) Σ_c n_i n_j n_k n_l ε_kl = (2k/(√3 t)) Σ n n n n ε.
    # Σ n_x⁴ = Σ n_y⁴ = 1 + 2/16 = 9/8, Σ n_x² n_y² = 2·(1/4)(3/4) = 3/8, so
    # C11 = C22 = (2k/(√3 t))·9/8 = 3√3 k/(4t), C12 = C66 = √3 k/(4t) = C11/3.
    # Oedometric (ε_yy alone): dσ_yy/dε = C11, dσ_xx/dε = C12; biaxial (σ_xx held):
    # dσ_yy/dε = C11 - C12²/C11 = 8/9 C11; simple shear: dτ/dγ = C66.
    # Each disc is a centre of symmetry, so the lattice deforms affinely (no relaxation).
    # Tolerance: the pre-compression δ0 = 1e-3·2R (so no contact opens) and the strain range
    # 1e-3 change the tangent by O(1e-3) each (geometric stiffness f0/a, rotation of the
    # contacts); the dashpot adds η·L·l, constant at a constant rate, an offset only: 1 %.
    k_over_t = E  # k_n = E t
    c11 = 3 * math.sqrt(3) / 4 * k_over_t
    c12 = c11 / 3
    a = 2 * R * (1 - 1e-3)
    f0 = E * 1.0 * (2 * R - a)
    sigma0 = math.sqrt(3) * f0 / (a * 1.0)  # (1/(A_p t))·Σ f0 a n⊗n = 3 f0 a/(2 A_p t) I
    pb = layout_batch(
        [hexagonal(8, 8, a)],
        friction=0.0,
        loading=loading,
        confining_stress=sigma0,
        strain_rate=0.005,
        max_strain=1e-3,
        strain_increment=1e-4,
    )
    pb.run()
    out = pb.collect(0.0)[0]
    assert out["status"] == "done", out.get("error")
    cell = out["series"]["cell"]
    eps = np.array(cell["strain"])
    np.testing.assert_allclose(cell["stress_xx_Pa"][0], sigma0, rtol=1e-3)
    np.testing.assert_allclose(cell["stress_yy_Pa"][0], sigma0, rtol=1e-3)
    fit = eps >= 2e-4  # past the lateral servo's start-up (a few of its time constants)

    def slope(col):
        return np.polyfit(eps[fit], np.array(cell[col])[fit], 1)[0]

    if loading == "oedometric":
        np.testing.assert_allclose(slope("stress_yy_Pa"), c11, rtol=0.01)
        np.testing.assert_allclose(slope("stress_xx_Pa"), c12, rtol=0.01)
    elif loading == "biaxial":
        np.testing.assert_allclose(slope("stress_yy_Pa"), 8 / 9 * c11, rtol=0.01)
        np.testing.assert_allclose(np.array(cell["stress_xx_Pa"])[fit], sigma0, rtol=0.01)
    else:
        tau = -np.array(cell["stress_xy_Pa"])
        np.testing.assert_allclose(np.polyfit(eps[fit], tau[fit], 1)[0], c12, rtol=0.01)
        np.testing.assert_allclose(out["series"]["stress_strain"]["stress_Pa"], tau)


def test_frictionless_packing_symmetric_stress_at_the_servo_target():
    # A frictionless packing carries normal forces only, f ∥ l, so Σ f ⊗ l is symmetric but for
    # float32 rounding of each f_i l_j (~1e-7 of a contact's term, a few hundred terms): 1e-5 p0.
    # At the end of the isotropic servo every component is within servo_tolerance of p0·I.
    p = params(friction=0.0, particles=100, servo_tolerance=0.01, max_strain=0.01)
    pb = P.PeriodicBatch([P.PeriodicWorld(Case("a", p, 3))], "cpu")
    while pb.progress.numpy()[0]["phase"] < 3:
        pb.steps(50)
        assert pb.world_status.numpy()[0] == 0, pb.failure_reasons()
    s = pb.world_stress.numpy()[0]
    p0 = p["confining_stress"]
    assert abs(s[0, 1] - s[1, 0]) < 1e-5 * p0
    pr = pb.progress.numpy()[0]
    assert pr["stress_error"] < 0.01
    # the first sample is the balanced state (the axial rate acts from the next step)
    pb.run()
    c = pb.collect(0.0)[0]["series"]["cell"]
    assert abs(c["stress_xx_Pa"][0] / p0 - 1) < 0.01 and abs(c["stress_yy_Pa"][0] / p0 - 1) < 0.01
    assert abs(c["stress_xy_Pa"][0]) < 0.01 * p0


def test_batch_invariance_and_common_packings():
    # a world's curve is bit-identical alone and beside other worlds; worlds of one seed
    # whose parameters differ only in what genesis does not use share the packing bit for bit
    kw = dict(particles=64, max_strain=0.01, max_inertial_number=1e-3, friction=0.3)
    alone = SC.run([Case("a", params(**kw), 5)])[0]
    batch = SC.run(
        [
            Case("b", params(**{**kw, "particles": 80}), 6),
            Case("a", params(**kw), 5),
            Case("c", params(**{**kw, "rolling_friction": 0.2}), 5),
        ]
    )
    assert alone.status == "done" and batch[1].status == "done"
    assert alone.series == batch[1].series
    assert alone.metrics["steps"] == batch[1].metrics["steps"]
    # same seed, rolling resistance on: the same packing at the end of genesis, another curve
    worlds = [P.PeriodicWorld(Case(k, params(**{**kw, "rolling_friction": m}), 5)) for k, m in (("a", 0.0), ("c", 0.2))]
    pb = P.PeriodicBatch(worlds, "cpu")
    pb.run(until_phase=1)
    while np.any(pb.progress.numpy()["phase"] < 2):  # to the step where genesis ends, and no further
        pb.steps(1)
    assert np.all(pb.progress.numpy()["phase"] == 2)
    s = pb.particle_s.numpy()
    assert np.array_equal(s[:64], s[64:])
    assert batch[2].series["stress_strain"] != alone.series["stress_strain"]


def test_rolling_resistance_raises_biaxial_strength():
    # rolling resistance (Ai et al. 2011) resists the grains' rolling, the mechanism by which
    # a disc packing shears at low stress, so the biaxial peak deviator rises (measured at
    # μ = 0.3, μ_r = 0.3, 100 discs: +25 to +47 % for three seeds). Asked: more than 5 %; both
    # worlds start from one packing (same seed), so packing noise does not enter.
    kw = dict(particles=100, max_strain=0.06, max_inertial_number=1e-3, friction=0.3, loading="biaxial")
    base, roll = SC.run([Case("a", params(**kw), 1), Case("b", params(**kw, rolling_friction=0.3), 1)])
    assert base.status == "done" and roll.status == "done"
    p0 = base.params["confining_stress"]
    q_base = base.metrics["peak_stress_Pa"] - p0
    q_roll = roll.metrics["peak_stress_Pa"] - p0
    assert q_roll > 1.05 * q_base, (q_base, q_roll)


def test_oedometric_confinement_stiffer_than_biaxial():
    # the constrained modulus exceeds the biaxial one (M = K + G > E-type modulus in 2D), and
    # σ_xx rises in the oedometer while the biaxial servo holds it at the confining stress
    kw = dict(particles=100, max_strain=0.02, max_inertial_number=1e-3, friction=0.3)
    oed, bia = SC.run([Case("a", params(**kw, loading="oedometric"), 2), Case("b", params(**kw, loading="biaxial"), 2)])
    assert oed.metrics["modulus_1pct_Pa"] > bia.metrics["modulus_1pct_Pa"]
    p0 = oed.params["confining_stress"]
    assert oed.series["cell"]["stress_xx_Pa"][-1] > 1.1 * p0
    np.testing.assert_allclose(bia.series["cell"]["stress_xx_Pa"][-1], p0, rtol=0.05)


def test_validation_names_the_field():
    with pytest.raises(ValueError, match="strain_increment"):
        SC.validate({"strain_increment": 0.2, "max_strain": 0.1})
    with pytest.raises(ValueError, match="loading"):
        SC.validate({"loading": "triaxial"})
    r = SC.run([Case("a", params(particles=16, radius=0.5e-3), 0)])[0]
    assert r.status == "failed" and "particles" in r.error


def test_diagnosis_engine_simulator_runs_periodic():
    # the diagnosis's simulator takes scenario="periodic" as it is: curves as compression's
    from gelsweep.engine.diagnosis.analysis import EngineSimulator

    sim = EngineSimulator(scenario="periodic")
    good = {"particles": 64, "max_strain": 0.01, "max_inertial_number": 1e-3, "friction": 0.3}
    out = sim([(good, 1), ({**good, "loading": "triaxial"}, 1)])
    strain, stress = out[0]
    assert strain[0] == 0.0 and strain[-1] >= 0.01 and np.all(np.diff(strain) > 0)
    assert stress[0] == pytest.approx(SC.validate({})["confining_stress"], rel=0.02)
    assert out[1] is None and "loading" in sim.errors[1]


@pytest.mark.slow
def test_periodic_cell_less_noise_per_particle_step_than_walled():
    # The claim of docs/periodic-cell.md, on packings the table did not use (seeds 200-207):
    # averaging k packings divides the noise by √k, so CV²·(particle-steps per curve) compares
    # the two at equal cost. Measured 11× (ε = 0.05) and ~150× (ε = 0.01) in favour of a
    # 256-disc oedometric cell against the 442-disc 14 mm × 7 mm box; with 8 packings a CV is
    # uncertain by ±27 %, CV² by ±55 %, so the test asks for 3× and 10×.
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "bench" / "periodic_noise.py"
    spec = importlib.util.spec_from_file_location("periodic_noise", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    cell = bench.measure("periodic", bench.periodic(256, "oedometric"), 8, 200)
    box = bench.measure("compression", bench.walled(7e-3), 8, 200)
    assert cell["done"] == 8 and box["done"] == 8
    for e, factor in ((0.05, 3.0), (0.01, 10.0)):
        merit_cell = cell[f"cv_rise@{e}"] ** 2 * cell["particle_steps_per_curve"]
        merit_box = box[f"cv_rise@{e}"] ** 2 * box["particle_steps_per_curve"]
        assert merit_box > factor * merit_cell, (e, merit_cell, merit_box)
