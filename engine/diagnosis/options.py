"""What a diagnosis calibrates, which candidate causes it tries, and its simulation budget."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from ..params import ParamError

__all__ = ["DiagnosisOptions", "DIAGNOSABLE", "STRATEGIES"]

DIAGNOSABLE = ("compression", "periodic")
"""Scenarios whose ``series["stress_strain"]`` a diagnosis can compare with measured curves."""
STRATEGIES = ("filter", "staged")


@dataclass
class DiagnosisOptions:
    """Options of one diagnosis run (SI units for every bound)."""

    scenario: str = "compression"
    """Scenario whose simulations are compared with the measured curves."""
    fixed: dict[str, Any] = field(default_factory=dict)
    """Scenario parameters held fixed (name → value, SI); per-test conditions in the measured file override them."""
    calibrate: dict[str, tuple[float, float]] = field(default_factory=lambda: {"modulus": (1e3, 1e5)})
    """Baseline parameters to calibrate, name → (low, high) in the parameter's SI unit."""
    candidates: tuple[str, ...] | None = None
    """Candidate causes to try (names from :data:`gelsweep.engine.diagnosis.candidates.CANDIDATES`); None = all."""
    seeds: int = 2
    """Packings averaged per simulated curve [-]."""
    samples: int = 12
    """Parameter samples per calibration iteration [-]."""
    iterations: int = 3
    """Calibration iterations (each one engine batch for all models) [-]."""
    holdout: tuple[str, ...] = ()
    """Test ids held out of the fit; empty = automatic (see the analysis)."""
    seed_offset: int = 0
    """First packing seed used by the analysis [-]."""
    strategy: str = "filter"
    """filter: every model's parameters together by the iterative Bayesian filter (``samples`` ×
    ``iterations``); staged: the baseline's modulus first, then each candidate's one parameter
    on ``points`` values with the modulus refitted by scaling (engine/diagnosis/staged.py)."""
    points: int = 3
    """staged: values of each candidate's parameter simulated before the refinement [-]."""
    refine: int = 1
    """staged: refinement rounds (one simulation per candidate at its emulated best) [-]."""
    verify_seeds: int = 2
    """Fresh packings on which every model's best is verified (at least 2) [-]."""
    measured_packings: float = 1.0
    """How many simulated specimens' worth of packings the measured curve averages [-]: its
    area over the simulated specimen's, times the specimens averaged (1: one specimen of the
    simulated size). Sets the specimen's packing-noise share of every interval."""

    def check(self) -> DiagnosisOptions:
        """Raise :class:`ParamError` naming the first inadmissible field."""
        if self.scenario not in DIAGNOSABLE:
            raise ParamError(
                "scenario", f"only {', '.join(map(repr, DIAGNOSABLE))} can be diagnosed so far; got {self.scenario!r}"
            )
        if self.strategy not in STRATEGIES:
            raise ParamError("strategy", f"must be one of {', '.join(STRATEGIES)}; got {self.strategy!r}")
        if self.strategy == "staged" and set(self.calibrate) != {"modulus"}:
            raise ParamError(
                "calibrate", "the staged strategy calibrates the modulus only (it is refitted by scaling the stress)"
            )
        if not (isinstance(self.measured_packings, (int, float)) and self.measured_packings > 0):
            raise ParamError("measured_packings", f"must be a number > 0; got {self.measured_packings!r}")
        for name, bounds in self.calibrate.items():
            if len(bounds) != 2 or not (0 < float(bounds[0]) < float(bounds[1])):
                raise ParamError("calibrate", f"{name}: bounds must be 0 < low < high; got {bounds!r}")
        for name, lo, hi in (
            ("seeds", 1, 64),
            ("samples", 2, 4096),
            ("iterations", 1, 50),
            ("points", 2, 64),
            ("refine", 0, 10),
            ("verify_seeds", 2, 64),
        ):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or not lo <= v <= hi:
                raise ParamError(name, f"must be a whole number in [{lo}, {hi}]; got {v!r}")
        self._check_against_scenario()
        if self.candidates is not None:
            from .candidates import CANDIDATES

            for c in self.candidates:
                if c not in CANDIDATES:
                    raise ParamError("candidates", f"unknown candidate {c!r}; known: {', '.join(CANDIDATES)}")
        return self

    def candidate_names(self) -> list[str]:
        """The candidates to try: the given ones, or all that the scenario has (no platens in a periodic cell)."""
        from .candidates import CANDIDATES

        names = list(self.candidates) if self.candidates is not None else list(CANDIDATES)
        if self.scenario != "compression":
            if self.candidates is not None and "platen_friction" in names:
                raise ParamError(
                    "candidates", f"platen_friction needs the walled test (compression), not {self.scenario}"
                )
            names = [n for n in names if n != "platen_friction"]
        return names

    def _check_against_scenario(self) -> None:
        """Fixed values and calibration bounds must be admissible scenario parameters (coerced in place)."""
        from .. import scenarios

        sc = scenarios.get(self.scenario)
        try:
            full = sc.validate(dict(self.fixed))
        except ParamError as e:
            raise ParamError("fixed", f"{e.field}: {e.reason}") from None
        self.fixed = {k: full[k] for k in self.fixed}
        for name, (lo, hi) in self.calibrate.items():
            for v in (lo, hi):
                try:
                    sc.validate({**self.fixed, name: v})
                except ParamError as e:
                    raise ParamError("calibrate", f"{name}: {e.reason}") from None

    def to_json(self) -> dict:
        d = asdict(self)
        d["calibrate"] = {k: [float(a), float(b)] for k, (a, b) in self.calibrate.items()}
        d["candidates"] = list(self.candidates) if self.candidates is not None else None
        d["holdout"] = list(self.holdout)
        return d

    @classmethod
    def from_json(cls, d: dict) -> DiagnosisOptions:
        """Build and check options from a JSON object; unknown keys are errors naming the key."""
        if not isinstance(d, dict):
            raise ParamError("options", "must be a JSON object")
        known = set(cls.__dataclass_fields__)
        for k in d:
            if k not in known:
                raise ParamError(k, f"unknown option; valid: {', '.join(sorted(known))}")
        kw = dict(d)
        if "calibrate" in kw:
            if not isinstance(kw["calibrate"], dict):
                raise ParamError("calibrate", "must map parameter names to [low, high]")
            try:
                kw["calibrate"] = {k: (float(v[0]), float(v[1])) for k, v in kw["calibrate"].items()}
            except (TypeError, ValueError, IndexError):
                raise ParamError("calibrate", "each entry must be [low, high] numbers") from None
        if kw.get("candidates") is not None:
            kw["candidates"] = tuple(kw["candidates"])
        if "holdout" in kw:
            kw["holdout"] = tuple(str(x) for x in kw["holdout"])
        if "fixed" in kw and not isinstance(kw["fixed"], dict):
            raise ParamError("fixed", "must be an object of parameter values")
        return cls(**kw).check()
