"""Bonds that break: PFC's linear parallel bond between grains (host side).

A parallel bond (Potyondy & Cundall 2004, "A bonded-particle model for rock", Int. J. Rock
Mech. Min. Sci. 41:1329, §2.2; PFC2D's ``linearpbond``) is a slab of cement of radius
R̄ = λ̄ min(R_a, R_b) glued across a contact, acting in parallel with the contact law. In 2D
(discs of thickness t) its cross-section has area A = 2 R̄ t and second moment I = (2/3) R̄³ t.
It carries a normal force, a shear force and a bending moment, each an elastic spring per
area of cross-section:

    F̄_n = k̄_n A (d - d0)                 (tension > 0; d0 the centre distance at formation)
    ΔF̄_s = k̄_s A Δu_s,   ΔM̄ = k̄_n I Δθ    (incremental: the contact's shear slip and relative spin)
    k̄_n = Ē/(R_a + R_b),  k̄_s = k̄_n/(k̄_n/k̄_s)   [Pa/m]

PFC's Ē, the bond's modulus, makes k̄_n size-free as this engine's ``deformability`` law
makes k_n: for equal grains at λ̄ = 1 the bond's normal stiffness k̄_n A is Ē t, the same as
the contact's at E_c = Ē. The bond's largest stresses are, at the edge of its cross-section,

    σ = F̄_n/A + |M̄| R̄/I        τ = |F̄_s|/A,

and it breaks for good (its forces vanish, it never forms again) the step either reaches its
strength: σ >= σ̄_c or τ >= τ̄_c.

Bonds form once, between grains that touch or lie within ``bond_gap`` of each other, when a
scenario asks (the compression scenario: at the end of genesis, as PFC bonds a specimen
once it is made). Each bond is held by both its grains in their own rows (slot-major, as
the neighbour rows), and both copies are advanced alike in canonical order (lower index
first), so each grain sums its bonds' forces itself: no float atomics, and a world's result
does not depend on what else shares the batch (engine/kernels/bonds.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .params import Param, ParamError

__all__ = ["Bonds", "BondArrays", "bond_params", "bonds_from", "bond_area", "BOND_SLOTS"]

BOND_SLOTS = 10  # bonds a grain may hold: a disc among smaller ones (radius spread 0.2) touches at most ~9


@dataclass(frozen=True)
class Bonds:
    """Parallel-bond properties of one world (SI units)."""

    modulus: float
    """Bond modulus Ē [Pa]: k̄_n = Ē/(R_a + R_b) [Pa/m]; > 0."""
    stiffness_ratio: float = 1.0
    """k̄_n/k̄_s [-], > 0."""
    tensile_strength: float = 100.0
    """σ̄_c: the bond breaks when F̄_n/A + |M̄|R̄/I reaches it [Pa]."""
    shear_strength: float = 100.0
    """τ̄_c: the bond breaks when |F̄_s|/A reaches it [Pa]."""
    radius_factor: float = 1.0
    """λ̄: bond radius R̄ = λ̄ min(R_a, R_b) [-]."""
    gap: float = 0.0
    """Largest gap between two grains' surfaces at which a bond forms [m]; 0: touching grains only."""

    def check(self) -> None:
        for name, v in (
            ("bond_modulus", self.modulus),
            ("bond_stiffness_ratio", self.stiffness_ratio),
            ("bond_tensile_strength", self.tensile_strength),
            ("bond_shear_strength", self.shear_strength),
            ("bond_radius_factor", self.radius_factor),
        ):
            if not v > 0:
                raise ParamError(name, f"must be > 0; got {v!r}")
        if self.gap < 0:
            raise ParamError("bond_gap", f"must be >= 0 m; got {self.gap!r}")


def bond_area(ra: float, rb: float, radius_factor: float, thickness: float) -> tuple[float, float, float]:
    """(R̄ [m], A = 2R̄t [m²], I = (2/3)R̄³t [m⁴]) of a bond between grains of radii ``ra``, ``rb``."""
    rbar = radius_factor * min(ra, rb)
    return rbar, 2.0 * rbar * thickness, 2.0 / 3.0 * rbar**3 * thickness


def bond_params() -> tuple[Param, ...]:
    """The parallel-bond parameters of a scenario that makes bonded specimens (off by default)."""
    return (
        Param(
            "bond_modulus",
            0.0,
            "Pa",
            "parallel-bond modulus Ē (PFC's linear parallel bond, formed between touching grains at the end of genesis): normal stiffness per area k̄_n = Ē/(R_a+R_b); 0 = no bonds",
            float,
            low=0.0,
        ),
        Param(
            "bond_stiffness_ratio",
            1.0,
            "-",
            "bond normal-to-shear stiffness ratio k̄_n/k̄_s",
            float,
            low=0.0,
            low_open=True,
        ),
        Param(
            "bond_tensile_strength",
            100.0,
            "Pa",
            "bond tensile strength σ̄_c: a bond breaks for good when F̄_n/A + |M̄|R̄/I reaches it",
            float,
            low=0.0,
            low_open=True,
        ),
        Param(
            "bond_shear_strength",
            0.0,
            "Pa",
            "bond shear strength τ̄_c: a bond breaks for good when |F̄_s|/A reaches it; 0 = the tensile strength",
            float,
            low=0.0,
        ),
        Param(
            "bond_radius_factor",
            1.0,
            "-",
            "bond radius multiplier λ̄: bond radius R̄ = λ̄ min(R_a, R_b), cross-section A = 2R̄t, I = (2/3)R̄³t",
            float,
            low=0.0,
            high=2.0,
            low_open=True,
        ),
        Param(
            "bond_gap",
            0.0,
            "m",
            "largest surface gap between two grains at which a bond forms (0: touching grains only)",
            float,
            low=0.0,
        ),
    )


def bonds_from(values: dict[str, Any]) -> Bonds | None:
    """The world's bonds from validated parameters; None when ``bond_modulus`` is 0 (no bonds)."""
    if not values.get("bond_modulus", 0.0) > 0:
        return None
    b = Bonds(
        modulus=values["bond_modulus"],
        stiffness_ratio=values["bond_stiffness_ratio"],
        tensile_strength=values["bond_tensile_strength"],
        shear_strength=values["bond_shear_strength"] or values["bond_tensile_strength"],
        radius_factor=values["bond_radius_factor"],
        gap=values["bond_gap"],
    )
    b.check()
    return b


class BondArrays:
    """Device arrays of a batch's bonds: per-grain rows of ``BOND_SLOTS`` (slot s of grain i
    at s·N + i) and per-world parameters, counts and the formation flag.

    ``world_bond_form``: 0 no bonds yet, 1 form them at the next step (a scenario, or
    ``WorldSpec.bond_at_start``, raises it), 2 formed.
    """

    def __init__(self, worlds, particle_count: int, device: str):
        import warp as wp

        N, W = particle_count, len(worlds)
        f32, i32 = np.float32, np.int32
        bl = [s.bonds for s in worlds]

        def per_world(values, dtype):
            return wp.array(np.asarray(values, dtype=f32 if dtype is float else i32), dtype=dtype, device=device)

        self.slots = BOND_SLOTS
        self.count = wp.zeros(N, dtype=int, device=device)
        self.partner = wp.array(np.full(N * BOND_SLOTS, -1, i32), dtype=int, device=device)
        self.intact = wp.zeros(N * BOND_SLOTS, dtype=int, device=device)
        self.rest = wp.zeros(N * BOND_SLOTS, dtype=float, device=device)  # centre distance at formation [m]
        self.shear = wp.zeros(N * BOND_SLOTS, dtype=float, device=device)  # shear force on the lower index [N]
        self.moment = wp.zeros(N * BOND_SLOTS, dtype=float, device=device)  # moment on the lower index [N m]
        self.world_modulus = per_world([b.modulus if b else 0.0 for b in bl], float)
        self.world_ratio = per_world([b.stiffness_ratio if b else 1.0 for b in bl], float)
        self.world_tensile = per_world([b.tensile_strength if b else 0.0 for b in bl], float)
        self.world_shear_strength = per_world([b.shear_strength if b else 0.0 for b in bl], float)
        self.world_radius_factor = per_world([b.radius_factor if b else 0.0 for b in bl], float)
        self.world_gap = per_world([b.gap if b else 0.0 for b in bl], float)
        self.world_form = per_world([1 if (b and s.bond_at_start) else 0 for b, s in zip(bl, worlds)], int)
        self.world_formed = wp.zeros(W, dtype=int, device=device)
        self.world_broken = wp.zeros(W, dtype=int, device=device)
