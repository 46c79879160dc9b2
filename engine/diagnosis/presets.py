"""Named configurations shared by ``gelsweep diagnose`` and ``gelsweep synthesize``.

A preset fixes the simulated specimen (scenario parameters) and the diagnosis budget; the
user's ``--set`` and explicit options override it. ``cpu`` is sized for a diagnosis of three
measured curves with every candidate on 2 cores within 10 minutes (measured: 5 minutes,
with rate-only tests sharing one simulation; docs/diagnosis.md gives the measurements).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from ..params import ParamError

__all__ = ["PRESETS", "Preset", "get_preset"]


@dataclass(frozen=True)
class Preset:
    """One named configuration: specimen, diagnosis options and synthesize defaults."""

    name: str
    description: str
    fixed: dict[str, Any] = field(default_factory=dict)
    """Scenario parameters (SI) of the simulated specimen."""
    options: dict[str, Any] = field(default_factory=dict)
    """DiagnosisOptions fields."""
    synthesize: dict[str, Any] = field(default_factory=dict)
    """Defaults of ``gelsweep synthesize``: strain_rates [1/s], seeds, noise [-], max_strain [-], points."""


# the staged search on 4 common packings, 3 values per candidate and one refinement
_STAGED = {
    "strategy": "staged",
    "calibrate": {"modulus": (1e3, 3e4)},
    "seeds": 4,
    "points": 3,
    "refine": 2,
    "verify_seeds": 2,
}
# three strain rates a decade apart, each curve the mean of 4 packings the analysis never uses
_SYNTHESIZE = {
    "strain_rates": (1e-3, 3e-3, 1e-2),
    "seeds": (1000, 1001, 1002, 1003),
    "noise": 0.02,
    "max_strain": 0.05,
    "points": 20,
}

PRESETS: dict[str, Preset] = {
    "cpu": Preset(
        "cpu",
        "8 mm × 4 mm frictional specimen (~130 discs of r = 0.2 mm, cut flat by one diameter), quasi-static "
        "speed-up; staged search on 4 common packings, 3 values per candidate and one refinement",
        fixed={
            "width": 8e-3,
            "height": 4e-3,
            "friction": 0.5,
            "wall_friction": 0.1,
            "trim": 0.4e-3,
            "max_inertial_number": 1e-3,
        },
        options=_STAGED,
        synthesize=_SYNTHESIZE,
    ),
    "cpu-cell": Preset(
        "cpu-cell",
        "periodic oedometric cell of 128 discs (r = 0.2 mm, μ 0.5) at a confining stress of 50 Pa, quasi-static "
        "speed-up; the staged search of cpu (no platens: platen friction needs the walled test)",
        fixed={
            "particles": 128,
            "friction": 0.5,
            "loading": "oedometric",
            "confining_stress": 50.0,
            "max_inertial_number": 1e-3,
        },
        options={"scenario": "periodic", **_STAGED},
        synthesize=_SYNTHESIZE,
    ),
}


def get_preset(name: str) -> Preset:
    """The preset called ``name``; :class:`ParamError` on ``preset`` listing the known ones."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ParamError("preset", f"unknown preset {name!r}; known: {', '.join(PRESETS)}") from None
