"""SPEC erratum 10: the seed's eq 2.8 makes the 2D modulus grow with grain size; the
`deformability` law does not."""

from __future__ import annotations

import numpy as np
import pytest

from gelsweep.engine import scenarios
from gelsweep.engine.scenarios import Case

SC = scenarios.get("compression")
RADII = (0.1e-3, 0.2e-3, 0.4e-3)  # powers of two apart: scaling by them is exact in floating point


def similar_specimen(law: str, r: float, seed: int = 1) -> Case:
    """A specimen scaled with λ = r / 0.2 mm (box 40r × 25r) by the similarity
    transformation under which its contact law leaves the test unchanged.

    deformability (k_n independent of R): lengths ×λ, times ×λ, masses ×λ², forces ×λ,
    so gravity ×1/λ, platen speed ×1; stresses and strains are unchanged → the
    modulus must not depend on r at all.
    seed, eq 2.8 (k_n ∝ R): lengths ×λ, times ×λ^½, masses ×λ², forces ×λ², so
    gravity ×1, platen speed ×λ^½; strains unchanged, stresses ×λ → modulus ∝ R.
    With λ a power of two (and λ^½ too, for the seed law) the scaling is exact in
    floating point, so packing noise cancels and the law alone is tested.
    """
    lam = r / 0.2e-3
    if law == "deformability":
        modulus, gravity, speed = 3.9e3, 9.81 / lam, 1e-3
    else:
        modulus, gravity, speed = 3.9e3 / (4 * 0.2e-3), 9.81, 1e-3 * lam**0.5  # same k_n at r = 0.2 mm
    p = SC.validate(
        dict(
            stiffness_law=law,
            modulus=modulus,
            radius=r,
            width=40 * r,
            height=25 * r,
            gravity=gravity,
            platen_speed=speed,
            max_strain=0.1,
            strain_increment=2.5e-3,
            friction=0.3,
        )
    )
    return Case(f"{law}-{r:g}-{seed}", p, seed)


def test_deformability_modulus_is_size_free_and_seed_law_modulus_grows_with_r():
    cases = [similar_specimen("deformability", r) for r in RADII] + [
        similar_specimen("seed", r) for r in (0.1e-3, 0.4e-3)
    ]
    res = SC.run(cases)
    assert all(v.status == "done" for v in res), [v.error for v in res]
    assert all(v.metrics["inertial_number_max"] < 1e-3 for v in res)
    E = [v.metrics["modulus_Pa"] for v in res]
    # deformability: identical to the round-off of the least-squares fit (≪ ±15 %)
    assert E[1] == pytest.approx(E[0], rel=1e-5)
    assert E[2] == pytest.approx(E[0], rel=1e-5)
    # seed law: a 4× larger grain gives a 4× stiffer specimen
    assert E[4] / E[3] == pytest.approx(4.0, rel=1e-4)


# Both laws' contacts 10× stiffer than the thesis's 3.9 kPa gel. Under gravity a 10 mm column
# compacts by its weight over the contact stiffness, ρg(1-n)H/E_c ≈ 1-2 % at 3.9 kPa, the more
# for the softer contacts of small grains under eq 2.8, and a denser specimen is a stiffer one:
# at 3.9 kPa the seed law's moduli grew only as R^0.57-0.64. Only where the weight is
# negligible against k_n does eq 2.8 scale every force ∝ k_n ∝ R at the same geometry.
STIFF = 10.0


def fixed_box_specimen(law: str, r: float, seed: int) -> Case:
    # eq 2.8 with k_n at r = 0.1 mm equal to the deformability law's (k_n = 4 E_c r against E_c t)
    modulus = STIFF * (3.9e3 if law == "deformability" else 3.9e3 / (4 * 0.1e-3))
    p = SC.validate(
        dict(
            stiffness_law=law,
            modulus=modulus,
            radius=r,
            max_inertial_number=5e-4,
            max_strain=0.1,
            strain_increment=2.5e-3,
            friction=0.3,
        )
    )
    return Case(f"{law}-{r:g}-{seed}", p, seed)


@pytest.mark.slow
def test_fixed_box_modulus_against_radius(device):
    # The seed's own study: its 20 mm × 10 mm specimen, radii 0.1-0.4 mm (12 to 50 grain
    # layers). Packings per radius ∝ r² so every radius averages over ~2000-5000 discs; both
    # laws run on the same packings (same seeds, and at this stiffness gravity hardly
    # compacts either), so the packings' own size effects, the same for both laws, cancel
    # in the ratio E_seed/E_deformability: in a fixed box the deformability modulus itself
    # falls with R (measured on CPU: 2116, 1942, 1565 Pa at 3.9 kPa; 19.5, 14.4, 11.7 kPa
    # here; 12 layers at 0.4 mm), and the seed law's alone grew as R^0.57 at 3.9 kPa.
    seeds = {0.1e-3: (1,), 0.2e-3: (1, 2), 0.4e-3: tuple(range(1, 9))}
    cases = [fixed_box_specimen(law, r, s) for law in ("deformability", "seed") for r in RADII for s in seeds[r]]
    out = SC.run(cases, device=device)
    E = {}
    for c, v in zip(cases, out):
        assert v.status == "done", v.error
        law, r = c.id.split("-")[0], c.params["radius"]
        E.setdefault((law, r), []).append(v.metrics["modulus_Pa"])
    print({k: np.round(v, 0).tolist() for k, v in E.items()})
    ratio = np.array([np.mean(np.array(E["seed", r]) / np.array(E["deformability", r])) for r in RADII])
    # eq 2.8 against the size-free law: E_seed/E_def ∝ k_n,seed/k_n,def = R/0.1 mm, a slope of
    # 1 in log-log over a factor 4 in R. One packing's ratio scatters by 24 % at 0.4 mm
    # (measured on CPU; 8 packings: 8 % on the mean), little at 0.1 mm, where the two laws
    # nearly coincide (ratio 1.07, from the radius spread), so the slope's standard error is
    # about 0.08/ln 4 ≈ 0.06 and ±0.25 is four of them (measured on CPU: 0.90 with the old time
    # step; 0.97 and 0.98 with the current one, one packing's ratio scattering 21 % at 0.4 mm)
    assert np.polyfit(np.log(RADII), np.log(ratio), 1)[0] == pytest.approx(1.0, abs=0.25), ratio
