"""What every scenario provides, and the case/result records the service stores."""

from __future__ import annotations

import abc
import hashlib
import json
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

from ..params import Param, ParamError, validate_params

__all__ = ["Case", "CaseResult", "Scenario", "params_hash"]


@dataclass
class Case:
    """One simulation to run: validated parameters and a packing seed."""

    id: str
    params: dict[str, Any]
    seed: int = 0
    inputs: dict[str, Any] = field(default_factory=dict)
    """Data that a parameter names, given with the case instead of read from a path
    (compression's ``packing``: the packing's CSV text)."""


@dataclass
class CaseResult:
    """What a finished case returns.

    ``metrics``: scalar results, names carry units (``modulus_Pa``).
    ``series``: named tables, each ``{column: [values]}`` with units in the column
    names (``{"stress_strain": {"strain": [...], "stress_Pa": [...]}}``).
    """

    id: str
    params: dict[str, Any]
    seed: int
    status: str  # "done" | "failed"
    error: str | None = None
    metrics: dict[str, Any] = field(default_factory=dict)
    series: dict[str, dict[str, list]] = field(default_factory=dict)

    def to_dict(self) -> dict:
        return asdict(self)


def params_hash(scenario: str, params: dict[str, Any], seed: int, engine_version: str) -> str:
    """Stable hash of what determines a result (for the result cache)."""
    blob = json.dumps({"s": scenario, "p": params, "seed": seed, "v": engine_version}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


ProgressFn = Callable[[float, str], None]


class Scenario(abc.ABC):
    """A named experiment: parameter table, validation, and a batched runner."""

    name: str = ""
    description: str = ""
    #: whether ``run`` takes particle snapshots (gelsweep.engine.snapshots) when a request is active
    takes_snapshots: bool = False
    params: tuple[Param, ...] = ()
    #: series that ``run`` fills, with their columns (for CSV export and plots)
    series_columns: dict[str, tuple[str, ...]] = {}

    def validate(self, values: dict[str, Any]) -> dict[str, Any]:
        """Full, typed parameter dict (defaults filled); raises ParamError naming the field."""
        out = validate_params(self.params, values)
        self.check(out)
        return out

    def check(self, p: dict[str, Any]) -> None:  # noqa: B027  an optional hook: no cross-field checks by default
        """Cross-field checks (override); raise ParamError(field, reason)."""

    def check_packing(self, text: str) -> None:  # noqa: B027  an optional hook: x, y, r is checked by the caller
        """Checks a ``packing`` given as CSV text beyond its x, y, r columns (override); raise ParamError("packing", reason)."""

    def implied_particles(self, p: dict[str, Any]) -> int:
        """Particles one case of these validated parameters simulates, for memory limits (0: not counted)."""
        return 0

    def batch_key(self, p: dict[str, Any]) -> str:
        """Cases with equal keys may share one engine batch."""
        return self.name

    @abc.abstractmethod
    def run(self, cases: list[Case], device: str = "cpu", progress: ProgressFn | None = None) -> list[CaseResult]:
        """Run ``cases`` as one batch on ``device``; one result per case, in order."""

    def plan(self, case: Case) -> tuple[int, int]:
        """(particles, step limit) of ``case``'s world from its host-side build, before any
        device work (``gelsweep run --dry-run``); ParamError/ValueError as ``run`` would fail it."""
        world = self.build(case)
        spec = getattr(world, "spec", world)
        return int(spec.n), int(spec.max_steps or 0)

    def build(self, case: Case):
        """The host-side world of ``case`` (a WorldSpec, or an object with ``.spec``)."""
        raise NotImplementedError(f"scenario {self.name} does not describe its worlds before running")

    def describe(self) -> dict:
        return {"name": self.name, "description": self.description, "params": [p.describe() for p in self.params]}


def require(cond: bool, field: str, reason: str) -> None:
    if not cond:
        raise ParamError(field, reason)
