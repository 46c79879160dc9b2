"""Cohesion laws (SPEC §3-4): Soulié capillary force, rupture, van der Waals, RH → ω_c,
bridge hysteresis and liquid conservation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gelsweep.engine.contact import VDW_CUTOFF, VDW_SEED, capillary_force, rupture_distance, vdw_force
from gelsweep.engine.genesis import jittered_positions
from gelsweep.engine.model import Batch, WorldSpec, critical_timestep
from gelsweep.engine.params import Cohesion, Material, water_content_from_humidity
from gelsweep.engine.solver import Simulator

R = 0.2e-3
GAMMA = 0.072
VB = 0.01 * R**3  # V* = V_b/R_a³ = 0.01


def test_soulie_force_hand_values():
    # R_a = R_b = 0.2 mm, V* = 0.01, θ = 0, γ = 0.072 N/m; ln V* = -4.60517
    # a = -1.1·0.01^-0.53 = -12.6297, b = -0.0082 ln V* + 0.48 = 0.517762,
    # c = 0.0018 ln V* + 0.078 = 0.0697107, π γ sqrt(R_a R_b) = 4.52389e-5 N
    # D = 0:      F = 4.52389e-5 (c + e^b)                    = 7.9075e-5 N
    # D = R/100:  F = 4.52389e-5 (c + e^(a·0.01 + b))         = 7.0068e-5 N
    # D = 0.999 D_rupture, D_rupture = V_b^(1/3) = 4.3089e-5 m: a D/R = -2.7183 → 8.1637e-6 N
    # float32 evaluation: 1e-5 relative
    assert capillary_force(0.0, R, R, VB, GAMMA, 0.0) == pytest.approx(7.9075e-5, rel=1e-4)
    assert capillary_force(R / 100, R, R, VB, GAMMA, 0.0) == pytest.approx(7.0068e-5, rel=1e-4)
    d_rup = rupture_distance(VB, 0.0)
    assert d_rup == pytest.approx(4.3089e-5, rel=1e-4)
    assert capillary_force(0.999 * d_rup, R, R, VB, GAMMA, 0.0) == pytest.approx(8.1637e-6, rel=2e-4)
    # in overlap the force keeps its D = 0 value
    assert capillary_force(-1e-6, R, R, VB, GAMMA, 0.0) == pytest.approx(7.9075e-5, rel=1e-4)
    # R_a is the larger radius whatever the argument order
    assert capillary_force(1e-6, R, 0.5 * R, VB, GAMMA, 0.3) == capillary_force(1e-6, 0.5 * R, R, VB, GAMMA, 0.3)
    # contact angle: D_rupture = (1 + θ/2) V_b^(1/3)
    assert rupture_distance(VB, 0.5) == pytest.approx(1.25 * 4.3089e-5, rel=1e-4)


@pytest.mark.parametrize("law", [VDW_SEED, VDW_CUTOFF])
def test_vdw_hand_values(law):
    # A = 1e-19 J, z0 = 0.5 nm, R_a = R_b = 0.2 mm → R_eq = 0.1 mm, z_max = R_eq/4 = 25 µm
    A, z0, req = 1e-19, 0.5e-9, 1e-4
    # from z0 to z_max both laws are A R_eq/(6 z²), zero beyond
    assert vdw_force(z0, R, R, A, z0, law) == pytest.approx(6.6667e-6, rel=1e-4)  # A R_eq/(6 z0²)
    assert vdw_force(10 * z0, R, R, A, z0, law) == pytest.approx(6.6667e-8, rel=1e-4)  # A R_eq/(6·(10 z0)²)
    assert vdw_force(0.999 * req / 4, R, R, A, z0, law) == pytest.approx(
        A * req / (6 * (0.999 * req / 4) ** 2), rel=1e-4
    )
    assert vdw_force(1.001 * req / 4, R, R, A, z0, law) == 0.0
    below = [vdw_force(z, R, R, A, z0, law) for z in (0.5 * z0, 0.0, -1e-7)]
    if law == VDW_SEED:
        # linear A R_eq z/(6 z0³) from 0 at contact; nothing in overlap
        assert below == [pytest.approx(3.3333e-6, rel=1e-4), 0.0, 0.0]
    else:
        # held at A R_eq/(6 z0²) below z0, at contact and in overlap alike
        assert below == [pytest.approx(6.6667e-6, rel=1e-4)] * 3


def test_water_content_from_relative_humidity():
    # t = 25 °C: e_w = 0.61094 exp(17.625·25/268.04) kPa = 3161.7 Pa;
    # AH = 0.5·3161.7/(461.5·298.15) = 0.011489 kg/m³; ω_c = 0.35/0.65 · AH/1000 = 6.1865e-6
    assert water_content_from_humidity(0.5, 25.0, 0.35) == pytest.approx(6.1865e-6, rel=1e-4)


def pair_world(wc=0.01, capillary=True, vdw=False):
    mat = Material(gravity=0.0, local_damping=0.0, cor=0.5)
    coh = Cohesion(capillary=capillary, water_content=wc, vdw=vdw)
    x = np.array([[0.0, 0.0], [3 * R, 0.0]])
    return WorldSpec(
        mat,
        x,
        np.array([R, R]),
        lo=(-0.01, -0.01),
        hi=(0.01, 0.01),
        dt=0.01 * critical_timestep(mat, R, R),
        cohesion=coh,
    )


def force_at_gaps(spec, gaps, device):
    """Teleport disc b to each gap in turn (at rest) and read the force on disc a."""
    b = Batch([spec], device=device)
    sim = Simulator(b)
    out = []
    for g in gaps:
        b.state.particle_x.assign(np.array([[0.0, 0.0], [2 * R + g, 0.0]], dtype=np.float32))
        b.state.particle_v.zero_()
        sim.rebuild_neighbors()
        sim.step()
        out.append(b.state.particle_f.numpy()[0, 0])
    return np.array(out)


@pytest.mark.parametrize("law", ["seed", "cutoff"])
def test_vdw_laws_between_discs_and_on_walls(device, law):
    # The contact kernel applies the law chosen, between discs (R_eq = R/2) and on a wall (a
    # mirror disc of the same radius: R_eq = R/2 too). z0 = 50 nm keeps the gaps tested far
    # above float32's resolution of the coordinates (~3e-11 m); A sets F0 = A R_eq/(6 z0²).
    # Overlapping by δ at rest, the spring pushes with k_n δ and the dashpot is idle, so the
    # force on a (along the line towards b) is -k_n δ + F_vdw: F_vdw = F0 under cutoff, 0
    # under seed. At z0/2, F0/2 (seed ramp) or F0 (cutoff). float32: 1e-4 relative.
    A, z0 = 1e-15, 50e-9
    f0 = A * (R / 2) / (6 * z0**2)
    mat = Material(gravity=0.0, local_damping=0.0, cor=0.5)
    kn = mat.modulus * mat.thickness
    coh = Cohesion(vdw=True, hamaker=A, z0=z0, vdw_law=law)
    delta = 1e-7
    pair = WorldSpec(
        mat,
        np.array([[0.0, 0.0], [3 * R, 0.0]]),
        np.array([R, R]),
        lo=(-0.01, -0.01),
        hi=(0.01, 0.01),
        dt=1e-6,
        cohesion=coh,
    )
    f = force_at_gaps(pair, [0.5 * z0, -delta, 2 * z0], device)
    ramp = 0.5 * f0 if law == "seed" else f0
    in_overlap = f0 if law == "cutoff" else 0.0
    assert f[0] == pytest.approx(ramp, rel=1e-3)
    assert f[1] == pytest.approx(-kn * delta + in_overlap, rel=1e-3)
    assert f[2] == pytest.approx(f0 / 4, rel=1e-3)  # A R_eq/(6 (2 z0)²), either law
    # a wall at x = 0: the disc at x = R + gap feels the pull towards it (-x)
    for gap, expect in ((0.5 * z0, ramp), (-delta, in_overlap - kn * delta)):
        spec = WorldSpec(
            mat,
            np.array([[R + gap, 0.0]]),
            np.array([R]),
            lo=(-0.01, -0.01),
            hi=(0.01, 0.01),
            dt=1e-6,
            walls=np.array([[0.0, -0.005, 0.0, 0.005]]),
            cohesion=coh,
        )
        b = Batch([spec], device=device)
        Simulator(b).step()
        assert -b.state.particle_f.numpy()[0, 0] == pytest.approx(expect, rel=1e-3), (gap, expect)


def test_bridge_hysteresis(device):
    # V_b = V_L,a + V_L,b = 2 ω_c (4/3) π R³ (one bridge each); D_rupture = V_b^(1/3)
    wc = 0.01
    vb = 2 * wc * 4 / 3 * math.pi * R**3
    d_rup = vb ** (1 / 3)
    approach = [2 * d_rup, 0.9 * d_rup, 0.5 * d_rup, 0.1 * d_rup, 1e-9]
    contact = [-1e-7]
    retreat = [1e-9, 0.1 * d_rup, 0.5 * d_rup, 0.9 * d_rup, 0.99 * d_rup, 1.02 * d_rup, 0.9 * d_rup]
    f = force_at_gaps(pair_world(wc), approach + contact + retreat, device)
    fa, fr = f[: len(approach)], f[len(approach) + 1 :]
    # approaching from afar: no bridge until contact
    np.testing.assert_array_equal(fa, 0.0)
    # pulled apart: the bridge pulls a towards b (+x) with Soulié's force up to rupture...
    for g, fx in zip(retreat[:5], fr[:5]):
        assert fx == pytest.approx(capillary_force(g, R, R, vb, GAMMA, 0.0), rel=2e-3)
    # ...and once ruptured it does not come back when the gap closes again
    assert fr[5] == 0.0 and fr[6] == 0.0


def test_liquid_is_conserved_over_bridges(device):
    # Σ over bridges of V_b = Σ over bridged particles of V_L,i (each particle's
    # liquid split evenly among its n_i bridges, seed eq 2.20)
    rng = np.random.default_rng(2)
    mat = Material(gravity=9.81, local_damping=0.3, friction=0.3)
    n = 40
    radii = rng.uniform(0.8 * R, 1.2 * R, n)
    x, s0 = jittered_positions(rng, radii, (R, R), (21 * R, 40 * R))
    walls = np.array([[0, 0, 22 * R, 0], [0, 0, 0, 60 * R], [22 * R, 0, 22 * R, 60 * R]])
    wc = 0.02
    spec = WorldSpec(
        mat,
        x,
        radii * s0,
        lo=(-R, -R),
        hi=(23 * R, 61 * R),
        dt=0.3 * critical_timestep(mat, 0.4 * R, R),
        walls=walls,
        cohesion=Cohesion(capillary=True, water_content=wc),
    )
    b = Batch([spec], device=device)
    sim = Simulator(b)
    sim.steps(int(0.2 / spec.dt))  # 0.2 s: the pile has fallen and bridged
    assert b.state.world_status.numpy()[0] == 0, b.state.world_fail.numpy()
    K = b.model.row_capacity
    state = b.state.nbr_state.numpy().reshape(K, n).T  # rows are slot-major
    idx = b.state.nbr_index.numpy().reshape(K, n).T
    cnt = b.state.nbr_count.numpy()
    nb = b.state.particle_nbridge.numpy()
    r = b.state.particle_radius.numpy().astype(float)
    vl = wc * 4 / 3 * math.pi * r**3
    pairs = {}
    for i in range(n):
        for s in range(cnt[i]):
            if state[i, s]:
                pairs.setdefault((min(i, idx[i, s]), max(i, idx[i, s])), 0)
                pairs[min(i, idx[i, s]), max(i, idx[i, s])] += 1
    assert len(pairs) > 10
    assert all(v == 2 for v in pairs.values())  # both rows agree on every bridge
    counts = np.zeros(n, int)
    for a, c in pairs:
        counts[a] += 1
        counts[c] += 1
    np.testing.assert_array_equal(counts, nb)
    total_bridges = sum(vl[a] / nb[a] + vl[c] / nb[c] for a, c in pairs)
    assert total_bridges == pytest.approx(vl[nb > 0].sum(), rel=1e-12)


@pytest.mark.slow
def test_compression_strength_grows_with_water_content(device):
    # the purpose of seed §3.6: strength against water content. Cohesion only matters where
    # bridges compete with weight and contact forces: discs of thickness t = 2r (a bridge of
    # ~8e-5 N against a weight of ~5e-7 N), E_c = 1 MPa so that the bridge force alone keeps
    # overlaps small, unconfined so that nothing but cohesion holds the specimen together.
    # No closed form gives the strength; the test asks for the ordering, per packing and in the
    # mean, and for a rise from ω_c = 0.001 to 0.05 larger than twice the packing scatter.
    # (Measured on CPU, 163 discs: mean peaks 379 / 513 / 616 Pa, each seed in order.)
    from gelsweep.engine import scenarios
    from gelsweep.engine.scenarios import Case

    sc = scenarios.get("compression")
    base = dict(
        width=8e-3,
        height=4e-3,
        thickness=4e-4,
        modulus=1e6,
        mode="unconfined",
        friction=0.5,
        max_inertial_number=1e-3,
        max_strain=0.1,
        strain_increment=0.005,
        capillary=True,
    )
    contents = (0.001, 0.01, 0.05)
    cases = [Case(f"w{w}-s{s}", sc.validate(dict(base, water_content=w)), s) for w in contents for s in range(3)]
    rs = sc.run(cases, device=device)
    assert all(r.status == "done" for r in rs), [r.error for r in rs]
    peak = np.array([r.metrics["peak_stress_Pa"] for r in rs]).reshape(len(contents), 3)
    assert np.all(np.diff(peak.mean(axis=1)) > 0), peak
    assert np.count_nonzero(np.all(np.diff(peak, axis=0) > 0, axis=0)) >= 2, peak  # in order for most packings
    assert peak[-1].mean() - peak[0].mean() > 2 * peak[0].std(), peak
