"""Two-disc impacts: restitution, the no-tension dashpot, energy conservation."""

from __future__ import annotations

import math

import pytest

from gelsweep.engine import scenarios
from gelsweep.engine.params import cor_to_damping_ratio
from gelsweep.engine.scenarios import Case

SC = scenarios.get("collision")


def run(device, **values):
    cases = [Case(str(k), SC.validate(v), 0) for k, v in enumerate(values["cases"])]
    return SC.run(cases, device=device)


def test_full_dashpot_restitution_equals_input(device):
    # Linear spring-dashpot, full dashpot: the relative normal velocity after impact is
    # exactly e·v0 for β = -ln e / sqrt(ln² e + π²) (seed eq 2.12, corrected). The
    # leapfrog dashpot lags by dt/2, an O(dt/t_c) error: with the collision's default
    # dt = 0.0025·dt_crit the contact spans ~550 steps, so the error is ~0.2 % ≪ 1 %.
    res = run(device, cases=[{"cor": e} for e in (0.1, 0.5, 0.9)])
    for e, r in zip((0.1, 0.5, 0.9), res):
        assert r.status == "done", r.error
        assert r.metrics["measured_cor"] == pytest.approx(e, rel=0.01)


def _clamped_ode_cor(e: float) -> float:
    """Restitution of m_c δ'' = -max(0, kδ + ηδ'), δ(0)=0, δ'(0)=1, until δ = 0 again.

    Integrated independently of the engine (scipy, rtol 1e-10); time in units of
    sqrt(m_c/k), so only β matters: η/(m_c) = 2β in those units.
    """
    from scipy.integrate import solve_ivp

    beta = cor_to_damping_ratio(e)

    def rhs(t, y):
        return [y[1], -max(0.0, y[0] + 2.0 * beta * y[1])]

    def back(t, y):
        return y[0]

    back.terminal, back.direction = True, -1
    sol = solve_ivp(rhs, (0, 50), [0.0, 1.0], events=back, rtol=1e-10, atol=1e-12, max_step=1e-3, first_step=1e-6)
    return -sol.y_events[0][0][1]


def test_no_tension_dashpot_matches_ode(device):
    ref = _clamped_ode_cor(0.5)
    assert ref == pytest.approx(0.550, abs=0.002)  # the value YADE and LAMMPS report
    res = run(device, cases=[{"cor": 0.5, "dashpot": "no_tension"}, {"cor": 0.2, "dashpot": "no_tension"}])
    # same O(dt/t_c) discretisation bound as the full dashpot: 1 %
    assert res[0].metrics["measured_cor"] == pytest.approx(ref, rel=0.01)
    assert res[1].metrics["measured_cor"] == pytest.approx(_clamped_ode_cor(0.2), rel=0.01)
    assert res[0].metrics["measured_cor"] > 0.5


UNEQUAL = [(1e-4, 2.5e-4), (2.5e-4, 1e-4)]  # both orders: the pair is computed lower index first


# factors of the shear-mode step, at which ω·dt = 0.82·factor for the pair's normal mode
# (equal radii); None is the scenario's default (0.0025), the contact then spans ~2700 steps
@pytest.mark.parametrize("radii", [(0.2e-3, 0.2e-3)] + UNEQUAL)
@pytest.mark.parametrize("factor", [None, 0.01, 0.04, 0.16])
def test_elastic_collision_conserves_energy(device, factor, radii):
    # e = 1 → β = 0: leapfrog is symplectic, so the only energy error comes from the
    # force switching on and off between steps: the overlap at the first contact step
    # is at most v·dt, an energy error ≤ k (v dt)² / (½ m_c v²) = 2 (ω dt)² per
    # contact edge, ω = sqrt(k/m_c). Bound: 2·2 (ω dt)² for entry plus exit, and 1e-6 for
    # float32 round-off (velocities: a relative ulp of 6e-8 per step, summed at random over
    # the contact's steps; positions are summed with compensation, see the next test).
    over = {"cor": 1.0, "radius_a": radii[0], "radius_b": radii[1]}
    if factor is not None:
        over["timestep_factor"] = factor
    r = run(device, cases=[over])[0]
    assert r.status == "done", r.error
    p = r.params
    m = [p["density"] * math.pi * p[f"radius_{c}"] ** 2 * p["thickness"] for c in "ab"]
    k = p["modulus"] * 2 * min(radii) * p["thickness"] / sum(radii)  # deformability law
    omega = math.sqrt(k * (m[0] + m[1]) / (m[0] * m[1]))
    bound = 4.0 * (omega * r.metrics["dt_s"]) ** 2
    assert abs(r.metrics["kinetic_energy_ratio"] - 1.0) <= bound + 1e-6, (r.metrics["kinetic_energy_ratio"], bound)
    assert r.metrics["measured_cor"] == pytest.approx(1.0, abs=2 * bound + 1e-3)


@pytest.mark.parametrize("radii", UNEQUAL)
def test_unequal_discs_restitution_at_the_default_step(device, radii):
    # Full dashpot: the measured restitution is e up to the scheme's O(dt/t_c) error, t_c the
    # contact's duration: at the default step (0.0025 of the critical one) a 0.1 mm disc
    # meeting a 0.25 mm one stays in contact for 2 700-5 100 steps, so 1/N < 4e-4 and the
    # tolerance is 0.1 % (a float64 copy of the scheme: 0.300003 for e = 0.3). Stored in
    # float32 without compensation, the 0.35 mm coordinate moved 13 ulps a step, rounded alike
    # step after step, and the restitution came out 0.3025 (+0.84 %).
    res = run(device, cases=[{"cor": e, "radius_a": radii[0], "radius_b": radii[1]} for e in (0.1, 0.3, 0.9)])
    for e, r in zip((0.1, 0.3, 0.9), res):
        assert r.status == "done", r.error
        assert r.metrics["contact_duration_s"] / r.metrics["dt_s"] > 2500
        assert r.metrics["measured_cor"] == pytest.approx(e, rel=1e-3), (e, r.metrics["measured_cor"])


def test_two_worlds_at_the_same_place_do_not_interact(device):
    # two collisions in worlds that occupy the same coordinates: each must equal its
    # solo run bit for bit (no cross-world contact, no shared cell).
    a = {"cor": 0.3, "speed": 0.02}
    b = {"cor": 0.8, "speed": 0.005, "radius_b": 0.15e-3}
    together = run(device, cases=[a, b])
    solo_a = run(device, cases=[a])[0]
    solo_b = run(device, cases=[b])[0]
    assert together[0].metrics["measured_cor"] == solo_a.metrics["measured_cor"]
    assert together[1].metrics["measured_cor"] == solo_b.metrics["measured_cor"]
    assert together[0].metrics["steps"] == solo_a.metrics["steps"]
