"""Candidate causes of a misfit: each a physical mechanism of the engine with one parameter.

A candidate names the scenario parameter it adds, the range it is calibrated over and how
that range is sampled (log or linear). Ranges that depend on the data (a relaxation time
against the test durations, an adhesion stress against the measured stresses) are derived
from it in :func:`candidate_space`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = ["CANDIDATES", "TIES", "Dimension", "Model", "candidate_space", "tie"]


@dataclass(frozen=True)
class Dimension:
    """One calibrated parameter: scenario name, bounds (SI), log or linear sampling."""

    name: str
    low: float
    high: float
    log: bool = False

    def to_unit(self, v: float) -> float:
        if self.log:
            return (math.log(v) - math.log(self.low)) / (math.log(self.high) - math.log(self.low))
        return (v - self.low) / (self.high - self.low)

    def from_unit(self, u: float) -> float:
        u = min(max(u, 0.0), 1.0)
        if self.log:
            return math.exp(math.log(self.low) + u * (math.log(self.high) - math.log(self.low)))
        return self.low + u * (self.high - self.low)


@dataclass
class Model:
    """The baseline or an extension: calibrated dimensions plus fixed parameter changes."""

    name: str
    mechanism: str
    dims: list[Dimension]
    fixed: dict = field(default_factory=dict)
    added: tuple[str, ...] = ()
    """Parameters this model adds to the baseline (what a diagnosis reports as the cause's)."""
    null: dict | None = None
    """Values of the added parameters at which this model IS the baseline (None: not nested)."""
    null_unit: float | None = None
    """Unit coordinate of the added dimension nearest to ``null`` (where the baseline's samples sit in this model's space)."""


# name → (mechanism, added scenario parameter or None for a discrete switch)
CANDIDATES: dict[str, tuple[str, str | None]] = {
    "power_law_stiffness": (
        "nonlinear normal stiffness F ∝ δ^m (Hertz-like stiffening with overlap)",
        "stiffness_exponent",
    ),
    "viscoelastic_contact": (
        "rate-dependent contact: a Maxwell arm (stiffness k_n, relaxation time τ) beside the normal spring",
        "relaxation_time",
    ),
    "rolling_resistance": (
        "rolling resistance at contacts (elastic-plastic moment, cap μ_r R_r F_n)",
        "rolling_friction",
    ),
    "cohesion": ("cohesion: a contact adhesion stress σ_a between touching particles", "adhesion"),
    "platen_friction": ("friction between the specimen and the platens", "platen_friction"),
    "stiffness_law": ("the other normal-stiffness law (seed eq 2.8 ↔ size-free deformability)", None),
    "large_deformation": (
        "a large-deformation contact law for soft grains (Tatara's, stiffening as grains are squeezed; to 0.6 strain)",
        None,
    ),
    "bond_strength": (
        "bonds that break: PFC parallel bonds between the grains (modulus E_c), tensile = shear strength σ̄_c",
        "bond_tensile_strength",
    ),
}
TIES: tuple[tuple[str, str], ...] = (("bond_modulus", "modulus"),)
"""(parameter, the one it follows): the bond_strength candidate's bonds are as stiff as the
contacts (Ē = E_c) at every modulus tried, so that scaling a curve's modulus scales the whole
model, bonds included (its strength, a stress, with it)."""


def tie(params: dict) -> dict:
    """``params`` with each tied parameter it holds set to the one it follows (:data:`TIES`)."""
    out = dict(params)
    for dst, src in TIES:
        if dst in out and src in out:
            out[dst] = out[src]
    return out


# candidates whose added parameter has no value at which the model is the baseline (bonds off
# is bond_modulus = 0, not a strength): not nested, calibrated from their own samples only
_NOT_NESTED = ("bond_strength",)


def _law_factor(law_from: str, law_to: str, radius: float, thickness: float) -> float:
    """E_c(law_to)/E_c(law_from) that gives the same k_n for equal radii R (k_n = E t, 4 E R or E R)."""
    k_def = thickness  # deformability: k_n = E_c t for equal radii
    k_seed = 4.0 * radius  # seed: k_n = 2 E_c (R + R)
    k_harm = radius  # harmonic: k_n = 2 E_c R R/(R + R)
    k = {"deformability": k_def, "seed": k_seed, "harmonic": k_harm}
    return k[law_from] / k[law_to]


def candidate_space(name: str, baseline: list[Dimension], base_params: dict, data_scale: dict) -> Model:
    """The model of candidate ``name``: baseline dimensions plus its own.

    ``base_params``: the baseline's full scenario parameters (validated, defaults filled);
    ``data_scale``: ``durations_s`` (test durations), ``stress_Pa`` (largest measured stress),
    ``radius_m`` (mean particle radius) for data-dependent ranges.
    """
    mech, param = CANDIDATES[name]
    dims = list(baseline)
    fixed: dict = {}
    if name == "power_law_stiffness":
        dims.append(Dimension("stiffness_exponent", 1.0, 2.5))
    elif name == "viscoelastic_contact":
        d = data_scale["durations_s"]
        dims.append(Dimension("relaxation_time", 0.01 * min(d), 10.0 * max(d), log=True))
    elif name == "rolling_resistance":
        dims.append(Dimension("rolling_friction", 0.0, 0.5))
    elif name == "cohesion":
        s = data_scale["stress_Pa"]
        dims.append(Dimension("adhesion", 1e-3 * s, 2.0 * s, log=True))
    elif name == "platen_friction":
        dims.append(Dimension("platen_friction", 0.0, 1.0))
    elif name == "stiffness_law":
        law = base_params.get("stiffness_law", "deformability")
        other = "seed" if law == "deformability" else "deformability"
        fixed["stiffness_law"] = other
        f = _law_factor(law, other, data_scale["radius_m"], base_params.get("thickness", 1.0))
        dims = [Dimension(d.name, d.low * f, d.high * f, d.log) if d.name == "modulus" else d for d in dims]
    elif name == "large_deformation":
        fixed["contact_law"] = "tatara"
    elif name == "bond_strength":
        # bonds as stiff as the contacts at the baseline's modulus (Ē = E_c: k̄_n A = k_n for
        # equal grains); a strength from far below to above the largest measured stress
        s = data_scale["stress_Pa"]
        fixed["bond_modulus"] = float(base_params.get("modulus", 3.9e3))
        dims.append(Dimension("bond_tensile_strength", 1e-2 * s, 3.0 * s, log=True))
    # null: the baseline's own value of the added parameter (the engine's "off" unless the
    # baseline sets it), where this model IS the baseline: the baseline's simulations are then
    # samples of this model too. Not for the stiffness-law switch, which adds no parameter.
    null = null_unit = None
    if param is not None and name not in _NOT_NESTED:
        null = {param: base_params[param]}
        at = float(base_params[param])
        if param == "platen_friction" and at < 0:
            at = float(base_params["wall_friction"])  # < 0: the platens have the walls' friction
        d = dims[-1]
        null_unit = d.to_unit(min(max(at, d.low), d.high))
    return Model(name, mech, dims, fixed, added=(param,) if param else tuple(fixed), null=null, null_unit=null_unit)
