"""Scenario registry: names → scenarios. Unknown names list the valid ones."""

from __future__ import annotations

from .base import Case, CaseResult, Scenario, params_hash

__all__ = ["Case", "CaseResult", "Scenario", "params_hash", "get", "names", "UnknownScenario"]


class UnknownScenario(KeyError):
    def __init__(self, name: str):
        self.name = name
        super().__init__(f"unknown scenario {name!r}; valid: {', '.join(names())}")

    def __str__(self) -> str:
        return self.args[0]

    def __reduce__(self):  # intact across a process boundary (CPU sub-batches)
        return (type(self), (self.name,))


def _registry() -> dict[str, Scenario]:
    from .collision import CollisionScenario
    from .compression import CompressionScenario
    from .extrusion import ExtrusionScenario
    from .periodic import PeriodicScenario
    from .repose import ReposeScenario

    return {
        s.name: s
        for s in (CollisionScenario(), CompressionScenario(), ExtrusionScenario(), PeriodicScenario(), ReposeScenario())
    }


_REG: dict[str, Scenario] | None = None


def registry() -> dict[str, Scenario]:
    global _REG
    if _REG is None:
        _REG = _registry()
    return _REG


def names() -> list[str]:
    return sorted(registry())


def get(name: str) -> Scenario:
    try:
        return registry()[name]
    except KeyError:
        raise UnknownScenario(name) from None
