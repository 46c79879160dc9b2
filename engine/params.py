"""Parameters: typed, unit-carrying, validated.

A scenario declares its parameters as a tuple of :class:`Param`. The same table drives
the CLI (``gelsweep params``), the API's validation and the engine's world builders, so
a bound or a unit lives in exactly one place. All values are SI.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

__all__ = [
    "Param",
    "ParamError",
    "Material",
    "Cohesion",
    "cor_to_damping_ratio",
    "validate_params",
    "saturation_vapour_pressure",
    "water_content_from_humidity",
]


class ParamError(ValueError):
    """A parameter value was rejected; ``field`` names it, ``reason`` says why."""

    def __init__(self, field: str, reason: str):
        self.field = field
        self.reason = reason
        super().__init__(f"{field}: {reason}")

    def __reduce__(self):  # so that it crosses a process boundary (CPU sub-batches) intact
        return (type(self), (self.field, self.reason))


@dataclass(frozen=True)
class Param:
    """One scenario parameter: name, default, unit, meaning and admissible values."""

    name: str
    default: Any
    unit: str
    doc: str
    kind: type = float
    choices: tuple | None = None
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False

    def bounds_text(self) -> str:
        if self.choices:
            return "|".join(str(c) for c in self.choices)
        if self.low is None and self.high is None:
            return ""
        lo = "" if self.low is None else ("(" if self.low_open else "[") + f"{self.low:g}"
        hi = "" if self.high is None else f"{self.high:g}" + (")" if self.high_open else "]")
        if self.low is None:
            return f"<{'' if self.high_open else '='} {self.high:g}"
        if self.high is None:
            return f">{'' if self.low_open else '='} {self.low:g}"
        return f"{lo}, {hi}"

    def coerce(self, value: Any) -> Any:
        """Convert ``value`` (possibly a CLI string) to this parameter's type and check it."""
        if self.kind is str:
            if not isinstance(value, str):
                raise ParamError(self.name, f"expected text, got {type(value).__name__}")
            v = value
        elif self.kind is bool:
            v = _to_bool(self.name, value)
        else:
            if isinstance(value, bool):
                raise ParamError(self.name, "expected a number, got a boolean")
            try:
                x = float(value) if isinstance(value, str) else value
                # int(1.5) is 1: a whole-number parameter given 1.5 (as text too) is refused, not truncated
                if self.kind is int and isinstance(x, float) and not (math.isfinite(x) and x == int(x)):
                    raise ParamError(self.name, f"expected a whole number, got {value!r}")
                v = self.kind(x)
            except (TypeError, ValueError, OverflowError) as e:
                if isinstance(e, ParamError):
                    raise
                raise ParamError(self.name, f"expected a number, got {value!r}") from None
            if isinstance(v, float) and not math.isfinite(v):
                raise ParamError(self.name, f"must be finite, got {value!r}")
        if self.choices is not None and v not in self.choices:
            raise ParamError(self.name, f"must be one of {', '.join(map(str, self.choices))}; got {v!r}")
        unit = "" if self.unit in ("-", "") else f" {self.unit}"
        if self.low is not None:
            if v < self.low or (self.low_open and v == self.low):
                raise ParamError(self.name, f"must be {'>' if self.low_open else '>='} {self.low:g}{unit}; got {v!r}")
        if self.high is not None:
            if v > self.high or (self.high_open and v == self.high):
                raise ParamError(self.name, f"must be {'<' if self.high_open else '<='} {self.high:g}{unit}; got {v!r}")
        return v

    def describe(self) -> dict:
        return {
            "name": self.name,
            "default": self.default,
            "unit": self.unit,
            "doc": self.doc,
            "type": self.kind.__name__,
            "bounds": self.bounds_text(),
            "choices": list(self.choices) if self.choices else None,
            "low": self.low,
            "high": self.high,
        }


def _to_bool(name: str, value: Any) -> bool:
    if isinstance(value, bool):
        return value
    if isinstance(value, (int, float)) and value in (0, 1):
        return bool(value)
    if isinstance(value, str) and value.lower() in ("on", "true", "yes", "1", "off", "false", "no", "0"):
        return value.lower() in ("on", "true", "yes", "1")
    raise ParamError(name, f"expected on/off, got {value!r}")


def validate_params(specs: tuple[Param, ...], values: dict[str, Any]) -> dict[str, Any]:
    """Fill defaults, coerce and bound-check every value; unknown names are errors."""
    by_name = {p.name: p for p in specs}
    unknown = sorted(set(values) - set(by_name))
    if unknown:
        raise ParamError(unknown[0], f"unknown parameter; valid names: {', '.join(sorted(by_name))}")
    out = {}
    for p in specs:
        out[p.name] = p.coerce(values[p.name]) if p.name in values else p.default
    return out


def cor_to_damping_ratio(cor: float) -> float:
    """Damping ratio β (dimensionless) for a coefficient of restitution, seed eq 2.12 corrected.

    β = -ln e / sqrt(ln² e + π²); e = 1 gives 0 (elastic), e = 0.1 gives 0.591.
    """
    if not (0.0 < cor <= 1.0):
        raise ParamError("cor", f"must be in (0, 1]; got {cor!r}")
    le = math.log(cor)
    return -le / math.sqrt(le * le + math.pi * math.pi)


STIFFNESS_LAWS = ("deformability", "seed", "harmonic")
from .large_strain import CONTACT_LAWS, LINEAR_OVERLAP_LIMIT, TATARA_OVERLAP_LIMIT  # noqa: E402

EXTENSION_NAMES = ("stiffness_exponent", "relaxation_time", "relaxing_ratio", "rolling_friction", "adhesion")
DASHPOTS = ("full", "no_tension")
MASS_MODELS = ("disc", "sphere")
VDW_LAWS = ("seed", "cutoff")


@dataclass
class Material:
    """Contact and particle properties of one world (SPEC §1-2)."""

    modulus: float = 3.9e3
    """Contact modulus E_c [Pa]."""
    stiffness_law: str = "deformability"
    """`deformability`: k_n = E_c·2·min(R_a,R_b)·t/(R_a+R_b); `seed`: k_n = 2·E_c·(R_a+R_b);
    `harmonic`: k_n = 2·E_c·R_a·R_b/(R_a+R_b), YADE's FrictMat law [-]."""
    stiffness_ratio: float = 0.5
    """k_n/k_s [-], > 0."""
    cor: float = 0.1
    """Normal coefficient of restitution e [-], in (0, 1]."""
    damping_ratio_shear_over_normal: float = 1.0
    """β_s/β_n [-]."""
    friction: float = 0.001
    """Particle-particle Coulomb friction μ [-]."""
    wall_friction: float = 0.001
    """Particle-wall Coulomb friction μ_w [-]."""
    local_damping: float = 0.5
    """Cundall local damping α [-], in [0, 1)."""
    density: float = 1140.0
    """Particle density ρ [kg/m³]."""
    thickness: float = 1.0
    """Disc thickness t [m] (PFC2D's unit thickness by default)."""
    dashpot: str = "full"
    """`full`: dashpot on the whole overlap; `no_tension`: F_n = max(0, ·) [-]."""
    mass_model: str = "disc"
    """`disc`: m = ρπr²t, I = mr²/2; `sphere`: m = 4/3ρπr³, I = 2/5 mr² [-]."""
    gravity: float = 9.81
    """Gravitational acceleration, acting along -y [m/s²]."""
    rotation: bool = True
    """Whether particles may rotate [-] (off only for verification tests)."""
    stiffness_exponent: float = 1.0
    """Power-law normal spring F = k_n δ (δ/δ_ref)^(m-1), δ_ref = 5 % of the smaller radius; 1 = linear [-]."""
    relaxation_time: float = 0.0
    """Viscoelastic contact: relaxation time τ of a Maxwell arm beside the normal spring; 0 = off [s]."""
    relaxing_ratio: float = 1.0
    """Stiffness of the Maxwell arm over k_n [-]."""
    rolling_friction: float = 0.0
    """Rolling resistance coefficient μ_r (moment cap μ_r R_r F_n, R_r = R_aR_b/(R_a+R_b)); 0 = off [-]."""
    adhesion: float = 0.0
    """Contact adhesion stress σ_a: touching particles attract with σ_a·2R_r·t; 0 = off [Pa]."""
    vdw_ramp: float = 0.0
    """Stiffness per metre of R_eq of the van der Waals ramp below z0, A/(6 z0³), for the time
    step: the `seed` law's linear ramp is a spring of A R_eq/(6 z0³) on a gap in (0, z0); 0
    when vdW is off or its law has no ramp (`cutoff` is constant below z0) [N/m²]."""
    contact_law: str = "linear"
    """Elastic normal force: `linear` (k_n δ) or `tatara` (large compression of soft grains, engine/large_strain.py) [-]."""
    poisson_ratio: float = 0.5
    """Grains' Poisson's ratio ν, used by `tatara` only; 0.5 is incompressible [-], in [0, 0.5]."""
    extra: dict = field(default_factory=dict)
    """Cohesion and model extensions, by name (see their own parameter tables)."""

    @property
    def beta_n(self) -> float:
        """Normal damping ratio β_n [-]."""
        return cor_to_damping_ratio(self.cor)

    @property
    def beta_s(self) -> float:
        """Shear damping ratio β_s [-]."""
        return self.beta_n * self.damping_ratio_shear_over_normal

    def check(self) -> None:
        """Raise :class:`ParamError` naming the first inadmissible field."""
        cor_to_damping_ratio(self.cor)
        if not self.stiffness_ratio > 0:
            raise ParamError("stiffness_ratio", f"k_n/k_s must be > 0; got {self.stiffness_ratio!r}")
        if not self.modulus > 0:
            raise ParamError("modulus", f"must be > 0 Pa; got {self.modulus!r}")
        for name in ("friction", "wall_friction"):
            if getattr(self, name) < 0:
                raise ParamError(name, f"must be >= 0; got {getattr(self, name)!r}")
        if not 0 <= self.local_damping < 1:
            raise ParamError("local_damping", f"must be in [0, 1); got {self.local_damping!r}")
        if not self.density > 0:
            raise ParamError("density", f"must be > 0 kg/m³; got {self.density!r}")
        if not self.thickness > 0:
            raise ParamError("thickness", f"must be > 0 m; got {self.thickness!r}")
        if self.stiffness_law not in STIFFNESS_LAWS:
            raise ParamError("stiffness_law", f"must be one of {', '.join(STIFFNESS_LAWS)}")
        if self.dashpot not in DASHPOTS:
            raise ParamError("dashpot", f"must be one of {', '.join(DASHPOTS)}")
        if self.mass_model not in MASS_MODELS:
            raise ParamError("mass_model", f"must be one of {', '.join(MASS_MODELS)}")
        if not 0.5 <= self.stiffness_exponent <= 3.0:
            raise ParamError("stiffness_exponent", f"must be in [0.5, 3]; got {self.stiffness_exponent!r}")
        for name in ("relaxation_time", "relaxing_ratio", "rolling_friction", "adhesion"):
            if getattr(self, name) < 0:
                raise ParamError(name, f"must be >= 0; got {getattr(self, name)!r}")
        if self.contact_law not in CONTACT_LAWS:
            raise ParamError("contact_law", f"must be one of {', '.join(CONTACT_LAWS)}; got {self.contact_law!r}")
        if not 0.0 <= self.poisson_ratio <= 0.5:
            raise ParamError("poisson_ratio", f"must be in [0, 0.5]; got {self.poisson_ratio!r}")
        if self.contact_law == "tatara" and self.stiffness_exponent != 1.0:
            # both replace the linear spring's force; which one would act is not for the user to guess
            raise ParamError(
                "stiffness_exponent",
                f"must be 1 with contact_law=tatara (the tatara law replaces the power-law spring); got {self.stiffness_exponent!r}",
            )

    @property
    def overlap_limit(self) -> float:
        """Overlap over the smaller radius above which a world fails, by contact law [-].

        Linear: half a radius, where a linear spring means nothing. Tatara: 1.4 radii, 70 %
        compression of two equal grains (a wall contact fails at half of it, the same
        compression of its one grain): the law holds to about 50 %, and the limit guards
        against a runaway past that (engine/large_strain.py).
        """
        return TATARA_OVERLAP_LIMIT if self.contact_law == "tatara" else LINEAR_OVERLAP_LIMIT

    @property
    def stiffness_peak_factor(self) -> float:
        """Largest tangent normal stiffness over k_n, for the critical time step [-].

        Power law: m (δ/δ_ref)^(m-1) at δ = 25 % of the radius; a Maxwell arm adds its
        stiffness (instantaneous response).
        """
        f = 1.0
        if self.stiffness_exponent > 1.0:
            f = self.stiffness_exponent * (0.25 / 0.05) ** (self.stiffness_exponent - 1.0)
        if self.relaxation_time > 0:
            f += self.relaxing_ratio
        return f


def material_params() -> tuple[Param, ...]:
    """The contact-law parameters shared by every scenario (Table 1 defaults)."""
    return (
        Param(
            "cor",
            0.1,
            "-",
            "normal coefficient of restitution e (0 = fully damped, 1 = elastic)",
            float,
            low=0.0,
            high=1.0,
            low_open=True,
        ),
        Param("friction", 0.001, "-", "particle-particle Coulomb friction coefficient μ", float, low=0.0),
        Param("wall_friction", 0.001, "-", "particle-wall Coulomb friction coefficient", float, low=0.0),
        Param("stiffness_ratio", 0.5, "-", "normal-to-shear stiffness ratio k_n/k_s", float, low=0.0, low_open=True),
        Param("modulus", 3.9e3, "Pa", "contact modulus E_c", float, low=0.0, low_open=True),
        Param(
            "stiffness_law",
            "deformability",
            "-",
            "k_n law: deformability (size-free in 2D, default), seed (eq 2.8, k_n = 2E_c(R_a+R_b)) or harmonic (k_n = 2E_c R_aR_b/(R_a+R_b), YADE FrictMat's law with E_c as its Young's modulus: for comparison with YADE)",
            str,
            choices=STIFFNESS_LAWS,
        ),
        Param("density", 1140.0, "kg/m^3", "particle density ρ", float, low=0.0, low_open=True),
        Param("local_damping", 0.5, "-", "Cundall local damping ratio α", float, low=0.0, high=1.0, high_open=True),
        Param("thickness", 1.0, "m", "disc thickness t (PFC2D unit thickness)", float, low=0.0, low_open=True),
        Param(
            "dashpot", "full", "-", "normal dashpot mode: full (PFC) or no_tension (F_n >= 0)", str, choices=DASHPOTS
        ),
        Param(
            "mass_model",
            "disc",
            "-",
            "disc (m = ρπr²t) or sphere (m = 4/3 ρπr³, monolayer comparison)",
            str,
            choices=MASS_MODELS,
        ),
        Param("gravity", 9.81, "m/s^2", "gravitational acceleration (along -y)", float, low=0.0),
        Param(
            "stiffness_exponent",
            1.0,
            "-",
            "power-law normal spring F = k_n δ (δ/δ_ref)^(m-1), δ_ref = 5 % of the smaller radius (1 = linear, 1.5 = Hertz-like)",
            float,
            low=0.5,
            high=3.0,
        ),
        Param(
            "relaxation_time",
            0.0,
            "s",
            "viscoelastic contact: relaxation time τ of a Maxwell arm (stiffness relaxing_ratio·k_n) beside the normal spring; 0 = off",
            float,
            low=0.0,
        ),
        Param("relaxing_ratio", 1.0, "-", "stiffness of the viscoelastic Maxwell arm over k_n", float, low=0.0),
        Param(
            "rolling_friction",
            0.0,
            "-",
            "rolling resistance μ_r (elastic-plastic, moment cap μ_r R_r F_n); 0 = off",
            float,
            low=0.0,
            high=1.0,
        ),
        Param(
            "adhesion",
            0.0,
            "Pa",
            "contact adhesion stress σ_a: touching particles attract with σ_a·2R_r·t (a simple contact bond); 0 = off",
            float,
            low=0.0,
        ),
        Param(
            "contact_law",
            "linear",
            "-",
            "elastic normal force: linear (k_n δ, fails at half a radius of overlap) or tatara (Tatara's large compression of soft elastic grains, stiffening beyond Hertz, to ~50 % grain compression; docs/large-strain.md)",
            str,
            choices=CONTACT_LAWS,
        ),
        Param(
            "poisson_ratio",
            0.5,
            "-",
            "grains' Poisson's ratio ν for contact_law=tatara (0.5 = incompressible, a hydrogel)",
            float,
            low=0.0,
            high=0.5,
        ),
        Param(
            "timestep_factor",
            0.2,
            "-",
            "time step as a fraction of the critical step: the damped leapfrog limit of a contact's normal and shear modes",
            float,
            low=0.0,
            high=10.0,
            low_open=True,
        ),
    )


def material_from(values: dict[str, Any]) -> Material:
    """Build a :class:`Material` from a validated parameter dict."""
    m = Material(
        modulus=values["modulus"],
        stiffness_law=values["stiffness_law"],
        stiffness_ratio=values["stiffness_ratio"],
        cor=values["cor"],
        friction=values["friction"],
        wall_friction=values["wall_friction"],
        local_damping=values["local_damping"],
        density=values["density"],
        thickness=values["thickness"],
        dashpot=values["dashpot"],
        mass_model=values["mass_model"],
        gravity=values["gravity"],
        contact_law=values.get("contact_law", "linear"),
        poisson_ratio=values.get("poisson_ratio", 0.5),
        **{k: values[k] for k in EXTENSION_NAMES if k in values},
    )
    if values.get("vdw") and values.get("vdw_law", "seed") == "seed":
        m.vdw_ramp = values["hamaker"] / (6.0 * values["z0"] ** 3)
    m.check()
    return m


R_VAPOUR = 461.5  # specific gas constant of water vapour [J/(kg K)]


def saturation_vapour_pressure(temperature_C: float) -> float:
    """Magnus formula (seed eq 2.23, constant corrected to 17.625) [Pa]."""
    return 1000.0 * 0.61094 * math.exp(17.625 * temperature_C / (temperature_C + 243.04))


def water_content_from_humidity(
    relative_humidity: float, temperature_C: float, porosity: float, water_density: float = 1000.0
) -> float:
    """ω_c = ν/(1-ν) · AH/ρ_w with AH = RH e_w/(R_v T) (seed eqs 2.21-2.27) [-].

    ``relative_humidity`` is a fraction (0.5 for 50 %), ``porosity`` ν the pore fraction.
    """
    T = temperature_C + 273.15
    ah = relative_humidity * saturation_vapour_pressure(temperature_C) / (R_VAPOUR * T)
    return porosity / (1.0 - porosity) * ah / water_density


@dataclass
class Cohesion:
    """Capillary bridges and van der Waals attraction of one world (SPEC §3-4)."""

    capillary: bool = False
    """Capillary bridges on [-]."""
    water_content: float = 0.0
    """Liquid volume per solid volume ω_c [-]."""
    surface_tension: float = 0.072
    """Liquid surface tension γ [N/m]."""
    contact_angle: float = 0.0
    """Liquid-solid contact angle θ [rad]."""
    vdw: bool = False
    """Van der Waals attraction on [-]."""
    hamaker: float = 1e-19
    """Hamaker constant A [J]."""
    z0: float = 0.5e-9
    """Van der Waals cut-off distance z0 [m]."""
    vdw_law: str = "seed"
    """Van der Waals law below z0: `seed` (linear ramp from 0 at contact, 0 in overlap) or `cutoff` (held at A R_eq/(6 z0²), in overlap too) [-]."""
    walls: bool = True
    """Whether wall contacts get the same cohesion [-]."""

    def interaction_range(self, r_max: float) -> float:
        """Largest gap [m] at which a force can still act (neighbour rows must reach it)."""
        reach = 0.0
        if self.capillary and self.water_content > 0:
            vb = 2.0 * self.water_content * 4.0 / 3.0 * math.pi * r_max**3
            reach = max(reach, (1.0 + 0.5 * self.contact_angle) * vb ** (1.0 / 3.0))
        if self.vdw:
            reach = max(reach, 0.25 * 0.5 * r_max)  # z_max = R_eq/4, R_eq ≤ r_max/2
        return reach


def cohesion_params() -> tuple[Param, ...]:
    """Cohesion parameters (Table 2 defaults)."""
    return (
        Param("capillary", False, "-", "capillary bridges (Soulié force, Lian rupture) on|off", bool),
        Param(
            "water_content",
            0.0,
            "-",
            "liquid volume per solid volume ω_c (0 with relative_humidity > 0: from humidity)",
            float,
            low=0.0,
            high=0.5,
        ),
        Param(
            "relative_humidity",
            0.0,
            "-",
            "relative humidity RH as a fraction (0.5 = 50 %); gives ω_c via seed eqs 2.21-2.27",
            float,
            low=0.0,
            high=1.0,
        ),
        Param(
            "temperature_C",
            25.0,
            "degC",
            "temperature for the humidity → water content conversion",
            float,
            low=-40.0,
            high=100.0,
        ),
        Param("surface_tension", 0.072, "N/m", "liquid surface tension γ", float, low=0.0, low_open=True),
        Param("contact_angle", 0.0, "deg", "liquid-solid contact angle θ", float, low=0.0, high=90.0),
        Param("vdw", False, "-", "van der Waals attraction on|off", bool),
        Param("hamaker", 1e-19, "J", "Hamaker constant A (1e-20..1e-19 J)", float, low=0.0, low_open=True),
        Param("z0", 0.5e-9, "m", "van der Waals cut-off distance z0", float, low=0.0, low_open=True),
        Param(
            "vdw_law",
            "seed",
            "-",
            "van der Waals force below z0 (SPEC §4): seed (the thesis's, linear from 0 at contact to A R_eq/(6 z0²) at z0, 0 in overlap, so resting contacts feel none) or cutoff (the literature's, held at A R_eq/(6 z0²) for every gap below z0, overlap included)",
            str,
            choices=VDW_LAWS,
        ),
        Param("wall_cohesion", True, "-", "walls get the same cohesion on|off", bool),
    )


def cohesion_from(values: dict[str, Any], porosity: float) -> Cohesion:
    """Build a :class:`Cohesion` from validated parameters; ``porosity`` for the RH conversion."""
    wc = values["water_content"]
    rh = values["relative_humidity"]
    if wc > 0 and rh > 0:
        raise ParamError("relative_humidity", "give water_content or relative_humidity, not both")
    if rh > 0:
        wc = water_content_from_humidity(rh, values["temperature_C"], porosity)
    if values["capillary"] and wc <= 0:
        raise ParamError("water_content", "capillary bridges need water_content > 0 or relative_humidity > 0")
    return Cohesion(
        capillary=values["capillary"],
        water_content=wc,
        surface_tension=values["surface_tension"],
        contact_angle=math.radians(values["contact_angle"]),
        vdw=values["vdw"],
        hamaker=values["hamaker"],
        z0=values["z0"],
        vdw_law=values["vdw_law"],
        walls=values["wall_cohesion"],
    )
