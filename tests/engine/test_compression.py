"""Compression scenario: batch invariance, failure isolation, validation, the seed's errata."""

from __future__ import annotations

import numpy as np
import pytest

from gelsweep.engine import scenarios
from gelsweep.engine.params import ParamError
from gelsweep.engine.scenarios import Case

SC = scenarios.get("compression")
# a CPU-sized specimen: ~60 discs, a short test
TINY = dict(width=4e-3, height=3e-3, platen_speed=2e-3, max_strain=0.03, strain_increment=2e-3)


def case(cid, seed=1, **over):
    return Case(cid, SC.validate({**TINY, **over}), seed)


def assert_same_stress(device, s1, s0):
    """Bit-identical on CPU. On CUDA the dynamics are identical too, but the platen
    reaction σ is a float atomic sum over its ~10-30 contacts, whose order varies:
    float32 reassociation of n terms moves the sum by at most ~n·2^-24 ≈ 2e-6."""
    if device == "cpu":
        np.testing.assert_array_equal(s1, s0)
    else:
        np.testing.assert_allclose(s1, s0, rtol=1e-5, atol=1e-6 * np.abs(s0).max())


def curve(r):
    s = r.series["stress_strain"]
    return np.array(s["strain"]), np.array(s["stress_Pa"])


def test_case_alone_equals_case_in_mixed_batch(device):
    # batch invariance: forces are gathered per particle in an order fixed by the
    # world's own particles, each world has its own dt, grid and phases, so the
    # result must be bit-identical on CPU (and on GPU: no float atomics in dynamics).
    target = case("target", cor=0.3, friction=0.2)
    rng = np.random.default_rng(0)
    mates = [
        case(
            f"m{k}",
            seed=k + 5,
            cor=float(rng.uniform(0.1, 1.0)),
            friction=float(rng.uniform(0.0, 0.5)),
            modulus=float(rng.uniform(2e3, 8e3)),
            radius=float(rng.choice([0.18e-3, 0.2e-3, 0.25e-3])),
        )
        for k in range(15)
    ]
    alone = SC.run([target], device=device)[0]
    batch = SC.run(mates[:7] + [target] + mates[7:], device=device)
    inside = next(r for r in batch if r.id == "target")
    assert alone.status == inside.status == "done", (alone.error, inside.error)
    assert len(batch) == 16 and all(r.status == "done" for r in batch), [r.error for r in batch]
    e0, s0 = curve(alone)
    e1, s1 = curve(inside)
    assert len(e0) > 5
    np.testing.assert_array_equal(e0, e1)  # strain comes from the platen position: exact everywhere
    assert_same_stress(device, s1, s0)
    assert alone.metrics["steps"] == inside.metrics["steps"]


def test_unstable_world_fails_and_leaves_batch_mates_intact(device):
    good = case("good", cor=0.5)
    bad = case("bad", cor=0.5, timestep_factor=4.0)  # 4× the critical step: explodes
    solo = SC.run([good], device=device)[0]
    both = SC.run([bad, good], device=device)
    assert both[0].status == "failed"
    assert both[0].error and ("blow-up" in both[0].error or "overlap" in both[0].error or "escaped" in both[0].error)
    assert both[1].status == "done"
    assert_same_stress(device, curve(both[1])[1], curve(solo)[1])


def test_seed_parameter_set_cannot_carry_its_weight(device):
    # SPEC erratum 11: with eq 2.8, t = 1 m and E_c = 3.9 kPa, k_n ≈ 3.1 N/m while a
    # disc weighs 1.4e-3 N; a column of ~8 discs needs overlaps > radius: flagged.
    r = SC.run([case("seed", stiffness_law="seed")], device=device)[0]
    assert r.status == "failed"
    assert "overlap" in r.error
    # it fails in genesis, before any sample: no curve, and no metric of one
    assert not r.series and not any(k.endswith("_Pa") or k == "failed_at_strain" for k in r.metrics), r.metrics


def test_metrics_and_curve_shape(device):
    r = SC.run([case("one", cor=0.5)], device=device)[0]
    assert r.status == "done", r.error
    m = r.metrics
    for key in (
        "modulus_Pa",
        "modulus_1pct_Pa",
        "peak_stress_Pa",
        "residual_stress_Pa",
        "porosity_reached",
        "coordination",
    ):
        assert key in m and np.isfinite(m[key]), key
    e, s = curve(r)
    assert e[0] == pytest.approx(0.0, abs=1e-3) and e[-1] >= TINY["max_strain"] - 1e-6
    # strain samples at the fixed increments, each at or just past its target
    assert np.all(np.diff(e) > 0)
    assert np.all(e >= np.arange(len(e)) * TINY["strain_increment"] - 1e-6)
    assert 0.05 < m["porosity_reached"] < 0.5
    assert 3.0 < m["coordination"] < 6.5
    assert m["modulus_Pa"] > 0 and m["peak_stress_Pa"] >= m["residual_stress_Pa"]
    assert m["particle_count"] == pytest.approx(61, abs=10)
    # measured quantities have their own names: a metric named as a parameter (porosity,
    # particles, water_content) would replace the input in the results tables
    assert not {p.name for p in SC.params} & set(m), sorted({p.name for p in SC.params} & set(m))


@pytest.mark.parametrize(
    "over,field",
    [
        ({"cor": 0.0}, "cor"),
        ({"cor": 1.5}, "cor"),
        ({"stiffness_ratio": 0.0}, "stiffness_ratio"),
        ({"stiffness_ratio": -1.0}, "stiffness_ratio"),
        ({"friction": -0.1}, "friction"),
        ({"wall_friction": -0.1}, "wall_friction"),
        ({"radius": 0.0}, "radius"),
        ({"radius": -1e-4}, "radius"),
        ({"radius": 2e-3, "width": 4e-3}, "radius"),  # a box smaller than a few particles
        ({"mode": "sideways"}, "mode"),
        ({"stiffness_law": "hertz"}, "stiffness_law"),
        ({"nonsense": 1}, "nonsense"),
        ({"cor": "abc"}, "cor"),
        ({"trim": -1e-4}, "trim"),
        ({"trim": 2e-3}, "trim"),  # half the 3 mm box or more
        ({"loading": "torsion"}, "loading"),
        ({"loading": "shear", "max_strain": 0.7}, "max_strain"),  # 2.1 mm: past the 2 mm overhang
    ],
)
def test_invalid_parameters_name_the_field(over, field):
    with pytest.raises(ParamError) as e:
        SC.validate({**TINY, **over})
    assert e.value.field == field
    assert field in str(e.value)


def test_packing_from_csv_is_used_exactly(tmp_path, device):
    from gelsweep.engine.genesis import jittered_positions

    rng = np.random.default_rng(3)
    radii = rng.uniform(0.18e-3, 0.22e-3, 40)
    x, _ = jittered_positions(rng, radii / 0.45, (0.0, 0.0), (4e-3, 2.5e-3))
    f = tmp_path / "pack.csv"
    f.write_text("x,y,r\n" + "\n".join(f"{a},{b},{c}" for (a, b), c in zip(x, radii)))
    r = SC.run([case("csv", packing=str(f))], device=device)[0]
    assert r.status == "done", r.error
    assert r.metrics["particle_count"] == 40
    with pytest.raises(ParamError) as e:
        from gelsweep.engine.genesis import read_packing

        bad = tmp_path / "bad.csv"
        bad.write_text("x,y\n1,2\n")
        read_packing(str(bad))
    assert "r" in e.value.reason


def test_quasi_static_speed_up_is_bounded_and_reported(device):
    # I = (v/H0)·d·sqrt(ρ/p): the platen is sped up when seated until I at the seating
    # stress p0 equals the target; p is floored at p0, so I never exceeds it (the 0.1 %
    # allowance covers the float32 speed on the device). At a coarse step (0.5): the
    # near-frictionless discs (μ = 0.001) barely load the shear mode that sets the default.
    slow = {**TINY, "platen_speed": 1e-4, "max_inertial_number": 4e-4, "timestep_factor": 0.5}
    r = SC.run([case("fast", **slow)], device=device)[0]
    assert r.status == "done", r.error
    m = r.metrics
    assert m["platen_speedup"] > 1.5
    assert m["platen_speed_used_m_per_s"] == pytest.approx(1e-4 * m["platen_speedup"])
    assert m["inertial_number_max"] <= 4e-4 * 1.001
    assert m["quasi_static"] is True


def test_quasi_static_bound_is_inclusive_within_round_off():
    # a platen at max_inertial_number=1e-3 (the largest allowed) reads 1e-3 within float32
    # round-off; it is quasi-static. Clearly above (0.2 %) or no sample at all is not.
    from gelsweep.engine.scenarios.compression import is_quasi_static

    assert is_quasi_static([5e-4, 1.00000001e-3])
    assert not is_quasi_static([1.002e-3])
    assert not is_quasi_static([])


def test_packings_are_the_specimens_as_genesis_left_them(tmp_path):
    # make_packings writes each specimen the moment its genesis ends: alone or beside a case
    # that takes longer, the packing is the same (the early one is not loaded by its platen
    # meanwhile, nor, unconfined, left to spread without its side walls), and it fits the box.
    # Frictionless: the shear mode that sets the test's step carries no force, so 0.5 is safe.
    from gelsweep.engine.scenarios.compression import make_packings

    cases = [case(f"u{s}", seed=s, mode="unconfined", friction=0.0, timestep_factor=0.5) for s in (1, 2)]
    together = make_packings(cases, "cpu", tmp_path)
    for k, c in enumerate(cases):
        (tmp_path / c.id).mkdir()
        alone = make_packings([c], "cpu", tmp_path / c.id)[0]
        a, b = (np.loadtxt(p, delimiter=",", skiprows=1) for p in (together[k], alone))
        np.testing.assert_array_equal(a, b)
        assert a[:, 0].min() >= 0 and a[:, 0].max() <= TINY["width"]
        assert a[:, 1].min() >= 0 and a[:, 1].max() <= TINY["height"]
    r = SC.run([case("from_packing", mode="unconfined", packing=together[0], timestep_factor=0.5)], device="cpu")[0]
    assert r.status == "done", r.error


def test_trim_cuts_the_specimen_flat_and_keeps_the_rest_as_made(tmp_path):
    # genesis is the same up to the cut, so the trimmed specimen is the untrimmed one less
    # exactly the discs whose top y + r lies above (highest top − trim), to the bit on CPU
    from gelsweep.engine.scenarios.compression import make_packings

    d = 2 * TINY.get("radius", 2e-4)
    (tmp_path / "cut").mkdir()
    (whole,) = make_packings([case("whole", seed=3)], "cpu", tmp_path)
    (cut,) = make_packings([case("cut", seed=3, trim=d)], "cpu", tmp_path / "cut")
    a, b = (np.loadtxt(p, delimiter=",", skiprows=1) for p in (whole, cut))
    top = a[:, 1] + a[:, 2]
    kept = a[top <= top.max() - d]
    assert 0 < len(a) - len(b) < len(a) / 4
    np.testing.assert_array_equal(b, kept)
    # the test reports what was cut, and starts from the lower, flatter top
    r0, r1 = SC.run([case("whole", seed=3), case("cut", seed=3, trim=d)], device="cpu")
    assert r0.status == r1.status == "done", (r0.error, r1.error)
    assert r0.metrics["particles_trimmed"] == 0 and r1.metrics["particles_trimmed"] == len(a) - len(b)
    assert r1.metrics["particle_count"] == len(b)
    assert r1.metrics["height_m"] <= top.max() - d


def test_shear_platen_slides_at_its_friction_and_a_rough_one_shears_the_specimen(device):
    # loading=shear: seated, the top platen holds its height and moves sideways; the curve is
    # γ = platen displacement / H0 against τ = F_x/(L t) on it. Reference, Coulomb at the
    # platen: each contact's shear force is capped at μ_p max(F_n, 0) (F_n with its dashpot,
    # as the platen's normal force sums it), so |F_x| <= μ_p F_y, with equality once every
    # platen contact slides; a contact its dashpot pulls into tension (F_n < 0, dashpot full)
    # lowers F_y but not the others' caps, by ~1e-5 of F_y here, hence the 1e-3 margin.
    # A smooth platen (μ_p = 0.1, far below what the disc friction 0.5 gives the assembly)
    # slides over the specimen: at the end τ/σ_n = μ_p to 2e-3 (1e-5 measured on CPU, every
    # contact at its cap; a contact that sticks, or σ_n sampled at another step than τ, shows
    # as more). Holding its height, it keeps the specimen near the seating stress (a platen
    # still moving down would press it far above: within a factor 2). A rough platen (0.8,
    # above the assembly's internal friction) cannot slide, so the specimen shears within, at
    # a τ/σ_n above the smooth 0.1 (by half at least) and below 0.8.
    over = dict(loading="shear", max_strain=0.1, strain_increment=5e-3, friction=0.5, wall_friction=0.1)
    # one batch with a compression case: each world shears or compresses by its own flag
    smooth, rough, axial = SC.run(
        [
            case("smooth", seed=1, platen_friction=0.1, **over),
            case("rough", seed=1, platen_friction=0.8, **over),
            case("axial", seed=1),
        ],
        device=device,
    )
    assert smooth.status == rough.status == axial.status == "done", (smooth.error, rough.error, axial.error)
    (alone,) = SC.run([case("smooth", seed=1, platen_friction=0.1, **over)], device=device)
    assert_same_stress(
        device,
        np.array(alone.series["stress_strain"]["stress_Pa"]),
        np.array(smooth.series["stress_strain"]["stress_Pa"]),
    )
    ratios = []
    for r, mu in ((smooth, 0.1), (rough, 0.8)):
        g, tau = curve(r)
        assert g[0] == pytest.approx(0.0, abs=1e-9) and g[-1] >= 0.1 - 5e-3
        assert np.all(np.diff(g) > 0)
        sn = r.metrics["normal_stress_Pa"]
        assert abs(tau[-1]) <= mu * sn * (1 + 1e-3)
        ratios.append(tau[-1] / sn)
    assert ratios[0] == pytest.approx(0.1, rel=2e-3)
    seat = smooth.metrics["seating_stress_Pa"]
    assert 0.5 * seat < smooth.metrics["normal_stress_Pa"] < 2 * seat
    assert 1.5 * 0.1 < ratios[1] < 0.8
    # a compression run reports no normal stress of its own: its curve is the normal stress
    assert "normal_stress_Pa" not in axial.metrics


def test_a_packing_from_csv_resettles_for_at_most_five_fall_times(tmp_path):
    # A CSV packing is settled already; at another contact law it only re-settles, and its
    # world must not hold a batch for the 20 fall times a fresh genesis may take. With a
    # tolerance no settle can meet, the re-settle ends at the first check (every 100 steps)
    # at or after 5 × min_settle, where min_settle = fall time sqrt(2H/g) / dt; the floater
    # phase then checks once, 200 steps on, and the world is done. Stiff enough that 5 fall
    # times exceed the 20 000-step floor, so the 5× branch is the one tested.
    from gelsweep.engine.scenarios.compression import CompressionBatch, make_packings

    (path,) = make_packings([case("p")], "cpu", tmp_path)
    w = SC.build(case("stiff", packing=path, modulus=2e5, settle_tolerance=1e-12))
    min_settle, max_settle = w.cfg["genesis"]["min_settle_steps"], w.cfg["genesis"]["max_settle_steps"]
    assert 5 * min_settle > 20000 and max_settle == 5 * min_settle
    w.cfg["genesis_only"] = 1  # stop when the specimen is made
    cb = CompressionBatch([w], "cpu")
    cb.run_genesis(cb.max_steps, 500)
    steps = int(cb.batch.state.world_step.numpy()[0])
    settle_end = -(-max_settle // 100) * 100
    assert settle_end <= steps <= settle_end + 200, (steps, settle_end)
    # the metrics say that the cap, not the tolerance, ended it
    (r,) = SC.run([case("stiff", packing=path, modulus=2e5, settle_tolerance=1e-12)], device="cpu")
    assert r.metrics["resettle_capped"] is True and r.metrics["resettle_steps"] == settle_end
    assert r.metrics["resettle_unbalanced"] > 1e-12
    fresh = SC.build(case("fresh", modulus=2e5))
    gen = fresh.cfg["genesis"]
    assert gen["max_settle_steps"] == max(20 * gen["min_settle_steps"], 20000)


def _porosity_of(path, width):
    """1 - Σπr²/(L·h), h the highest disc top: the porosity compression reports at seating."""
    a = np.loadtxt(path, delimiter=",", skiprows=1)
    return 1.0 - np.pi * np.sum(a[:, 2] ** 2) / (width * np.max(a[:, 1] + a[:, 2]))


def test_a_frictional_packing_from_csv_keeps_its_porosity(tmp_path):
    # A packing from CSV re-settles at the run's own contact law, friction and damping
    # included: settled without friction, a frictional packing slides into a denser one
    # before the test starts. 80 discs rain from a loose lattice (porosity 0.57) into the box
    # and settle at μ = 0.5 (measured 0.305) or μ = 0 (0.239): friction keeps them looser,
    # by far more than the 0.03 asked. Re-read at μ = 0.5, the frictional packing must keep
    # its porosity. Reference: n = 1 - Σπr²/(L h) of the file. What the file cannot carry is
    # each contact's shear spring, which friction must build again by slipping up to
    # μ (k_n/k_s) δ_n per contact; δ_n/2R is at most ρg(1-n)h/E_c ≈ 7e-3 at the bottom (the
    # gravity strain), so the height may change by ~0.5·0.5·7e-3/2 ≈ 1e-3 of itself and the
    # porosity by (1-n) of that, 7e-4: the tolerance is 2e-3 (measured: 7e-5), far below the
    # 0.066 the frictionless re-settle lost.
    from gelsweep.engine.genesis import jittered_positions
    from gelsweep.engine.scenarios.compression import make_packings

    box = dict(width=4e-3, height=6e-3)
    rng = np.random.default_rng(3)
    radii = rng.uniform(0.16e-3, 0.24e-3, 80)
    x, _ = jittered_positions(rng, radii / 0.45, (0.0, 0.0), (box["width"], box["height"]))
    rain = tmp_path / "rain.csv"
    rain.write_text("x,y,r\n" + "\n".join(f"{a},{b},{c}" for (a, b), c in zip(x, radii)))
    settled = {}
    for mu in (0.5, 0.0):
        (tmp_path / f"mu{mu}").mkdir()
        (path,) = make_packings(
            [case(f"mu{mu}", packing=str(rain), friction=mu, wall_friction=mu, **box)], "cpu", tmp_path / f"mu{mu}"
        )
        settled[mu] = path
    frictional = _porosity_of(settled[0.5], box["width"])
    assert frictional > _porosity_of(settled[0.0], box["width"]) + 0.03, (
        frictional,
        _porosity_of(settled[0.0], box["width"]),
    )
    r = SC.run([case("again", packing=settled[0.5], friction=0.5, wall_friction=0.5, **box)], device="cpu")[0]
    assert r.status == "done", r.error
    assert r.metrics["porosity_reached"] == pytest.approx(frictional, abs=2e-3)
    # settled already, its re-settle converges to the tolerance before the step cap
    assert r.metrics["resettle_capped"] is False and r.metrics["resettle_unbalanced"] < 1e-3
    assert 0 < r.metrics["resettle_steps"]


def test_genesis_leaves_no_disc_in_flight():
    # Every floater round grows the discs with fewer than three contacts by 1 %. With stiff
    # contacts that overlap launches some: here (61 discs of 0.4 mm, eq 2.8 at 97.5 MPa)
    # 32 were still in the air at up to 0.054 m/s when genesis ended, so the platen was placed
    # on a disc in flight. Under gravity a disc at rest needs a support, so a specimen as made
    # has no disc without a contact, and none moving at more than 1 % of sqrt(2 g r) (the
    # speed of a fall through one radius, 0.089 m/s): each round waits for the unbalanced
    # force to settle, for at most one fall time.
    from gelsweep.engine.scenarios.compression import CompressionBatch

    w = SC.build(
        Case(
            "stiff",
            SC.validate(
                dict(stiffness_law="seed", modulus=9.75e7, radius=0.4e-3, width=8e-3, height=6e-3, friction=0.3)
            ),
            1,
        )
    )
    w.cfg["genesis_only"] = 1  # stop when the specimen is made
    cb = CompressionBatch([w], "cpu")
    cb.run_genesis(cb.max_steps, 500)
    assert cb.batch.state.world_status.numpy()[0] == 1
    active = cb.batch.state.particle_active.numpy() != 0
    assert np.all(cb.batch.state.particle_ncontact.numpy()[active] > 0)
    speed = np.linalg.norm(cb.batch.state.particle_v.numpy()[active], axis=1)
    assert speed.max() < 0.01 * np.sqrt(2 * 9.81 * 0.4e-3), speed.max()


def _overlap_ratio_now(b, world):
    """max δ/min(R_a, R_b) of one world's present state, brute force in float64: pairs
    δ = R_a + R_b - |x_b - x_a|; walls δ = R - (distance to the segment)."""
    s0, n = b.model.np_world_particle_start[world], b.model.np_world_particle_count[world]
    on = b.state.particle_active.numpy()[s0 : s0 + n] != 0
    x = b.state.particle_x.numpy()[s0 : s0 + n][on].astype(float)
    r = b.state.particle_radius.numpy()[s0 : s0 + n][on].astype(float)
    d = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=2)
    pair = (r[:, None] + r[None, :] - d) / np.minimum(r[:, None], r[None, :])
    np.fill_diagonal(pair, 0.0)
    worst = pair.max()
    k0, kn = b.model.np_world_wall_start[world], b.model.np_world_wall_count[world]
    p0, p1 = b.control.wall_p0.numpy().astype(float), b.control.wall_p1.numpy().astype(float)
    active = b.control.wall_active.numpy()
    for k in range(k0, k0 + kn):
        if active[k]:
            seg = p1[k] - p0[k]
            u = np.clip(((x - p0[k]) @ seg) / (seg @ seg), 0.0, 1.0)
            dist = np.linalg.norm(p0[k] + u[:, None] * seg - x, axis=1)
            worst = max(worst, float(((r - dist) / r).max()))
    return worst


def test_max_overlap_is_the_largest_overlap_of_the_test(device):
    # The metric is the largest δ/min(R) over checks every OVERLAP_EVERY steps from seating
    # on, inside the captured step. Reference: the same batch stepped OVERLAP_EVERY steps at a
    # time (the same trajectory: stepping is bit-identical whatever the chunks), with the
    # overlap computed by brute force after each chunk for the seated worlds. The check in
    # the step sees the walls before they move that step, the reference after: the platen
    # moves v·dt, which shifts δ/R by v·dt/R_min; the float32 |x_b - x_a| (coordinates
    # ~1e-2 m, a few ulps ≈ 1e-9 m) by ~5e-6 more: tolerance 1e-4 + v·dt/R_min.
    from gelsweep.engine.scenarios.compression import OVERLAP_EVERY, CompressionBatch

    def make():
        return [SC.build(case("soft", modulus=2e3, max_strain=0.04)), SC.build(case("stiff", seed=2, modulus=2e4))]

    cb = CompressionBatch(make(), device)
    out = cb.collect(cb.run())
    ref = CompressionBatch(make(), device)
    peak, final = np.zeros(2), np.zeros(2)
    while np.any(ref.batch.state.world_status.numpy() == 0) and ref.sim.steps_taken < ref.max_steps:
        ref.sim.steps(OVERLAP_EVERY)
        for k in np.flatnonzero(ref.seated.numpy()):
            final[k] = _overlap_ratio_now(ref.batch, k)
            peak[k] = max(peak[k], final[k])
    for k, o in enumerate(out):
        assert o["status"] == "done", o
        m = o["metrics"]
        tol = 1e-4 + TINY["platen_speed"] * m["dt_s"] / (0.8 * 0.2e-3)
        assert m["max_overlap"] == pytest.approx(peak[k], abs=tol), (m["max_overlap"], peak[k], final[k])
        assert m["max_overlap"] < 0.5
    if device == "cpu":
        # the soft world's largest overlap is reached mid-test (0.097) and eases to 0.083 by its
        # end, so a check of the end state alone would fail the comparison above
        assert peak[0] > final[0] + 0.005, (peak, final)


def test_a_case_failing_mid_load_keeps_its_curve_to_the_failure(tmp_path, device):
    # Confined and soft, a linear contact must overlap to take the strain: with no room to
    # rearrange, δ/R ≈ 2ε on average, so a test to ε = 0.6 passes the 0.5 overlap limit
    # (the runaway failure) part-way. The failed case keeps its curve to the failure: the
    # same samples, bit for bit on CPU, as a run of the same case stopped earlier (the
    # trajectory does not depend on where the test ends), and its batch-mate is untouched.
    from gelsweep.engine.cli import write_outputs

    doomed = case("doomed", modulus=2e3, max_strain=0.6)
    early = case("early", modulus=2e3, max_strain=0.06)
    good = case("good", seed=2, cor=0.5)
    solo = SC.run([good], device=device)[0]
    out = SC.run([doomed, good, early], device=device)
    bad = out[0]
    assert bad.status == "failed" and "overlap" in bad.error, bad.error
    assert out[1].status == "done" and out[2].status == "done", (out[1].error, out[2].error)
    assert_same_stress(device, curve(out[1])[1], curve(solo)[1])
    e, s = curve(bad)
    m = bad.metrics
    # the platen froze with the world: the failure came after the last sample, within one increment
    assert 0.06 < e[-1] <= m["failed_at_strain"] < min(0.6, e[-1] + TINY["strain_increment"])
    assert np.all(np.diff(e) > 0) and np.all(np.isfinite(s))
    e0, s0 = curve(out[2])
    np.testing.assert_array_equal(e[: len(e0)], e0)
    assert_same_stress(device, s[: len(s0)], s0)
    # the metrics that curve supports: it covers both modulus fits (0-0.01, 0-0.1) and has a peak
    for key in ("modulus_Pa", "modulus_1pct_Pa", "peak_stress_Pa", "porosity_reached"):
        assert np.isfinite(m[key]), key
    assert m["peak_stress_Pa"] == pytest.approx(s.max())
    assert not np.isfinite(m["residual_stress_Pa"])  # no residual strength before the end of a test
    # the overlap it failed at (> 0.5 r) counts, from the state it froze in; float32 δ/R, as above
    assert m["max_overlap"] >= 0.5 - 1e-4

    write_outputs(SC, out, tmp_path, [])
    rows = (tmp_path / "curves.csv").read_text().splitlines()
    assert rows[0] == "case_id,strain,stress_Pa"
    assert sum(r.startswith("doomed,") for r in rows) == len(e)
    assert (tmp_path / "curves.png").stat().st_size > 0
    import json

    def no_nan(token):
        raise AssertionError(f"summary.json has {token}: not strict JSON")

    summary = json.loads((tmp_path / "summary.json").read_text(), parse_constant=no_nan)
    failed = next(c for c in summary["cases"] if c["id"] == "doomed")
    assert failed["status"] == "failed" and failed["metrics"]["residual_stress_Pa"] is None


def test_a_curve_cut_short_supports_only_the_fits_it_covers():
    # modulus_Pa is the fit over 0-0.1, modulus_1pct_Pa over 0-0.01: a failed case's curve
    # that stops before a window's end has no such modulus (a shorter fit is another number)
    from gelsweep.engine.scenarios.compression import partial_curve_metrics

    short = partial_curve_metrics(np.arange(0.0, 0.0605, 1e-3))
    assert np.isnan(short["modulus_Pa"]) and "modulus_1pct_Pa" not in short and np.isnan(short["residual_stress_Pa"])
    tiny = partial_curve_metrics(np.arange(0.0, 0.0055, 1e-3))
    assert np.isnan(tiny["modulus_Pa"]) and np.isnan(tiny["modulus_1pct_Pa"])
    assert set(partial_curve_metrics(np.arange(0.0, 0.1205, 1e-3))) == {"residual_stress_Pa"}


def test_the_modulus_fit_includes_its_last_sample():
    # SPEC §6: the modulus is the least-squares slope over 0 <= ε <= 0.1. The samples sit at
    # or just past their targets k·Δε (float32, plus a step's platen travel), so the one for
    # 0.1 lies a hair above 0.1 and must still count: the fit equals polyfit over samples 0-100
    from gelsweep.engine.scenarios.compression import fit_slope

    rng = np.random.default_rng(3)
    strain = (np.arange(121, dtype=np.float32) * np.float32(1e-3) + np.float32(2e-7)).astype(float)
    stress = 2e3 * strain + rng.normal(0.0, 5.0, len(strain))
    assert strain[100] > 0.1
    assert fit_slope(strain, stress, 0.1) == pytest.approx(np.polyfit(strain[:101], stress[:101], 1)[0], rel=1e-9)
    assert fit_slope(strain, stress, 0.01) == pytest.approx(np.polyfit(strain[:11], stress[:11], 1)[0], rel=1e-9)
