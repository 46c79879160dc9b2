"""The scenarios the service knows: the engine's registry by default, or an explicit set (tests)."""

from __future__ import annotations

from typing import Any


class UnknownScenario(KeyError):
    def __init__(self, name: str, valid: list[str]):
        self.name = name
        self.valid = valid
        super().__init__(f"unknown scenario {name!r}; valid: {', '.join(valid)}")

    def __str__(self) -> str:
        return self.args[0]


class Registry:
    """Name → scenario (objects with the engine's Scenario interface)."""

    def __init__(self, scenarios: dict[str, Any] | None = None):
        self._scenarios = scenarios

    def _all(self) -> dict[str, Any]:
        if self._scenarios is None:
            from gelsweep.engine import scenarios

            self._scenarios = dict(scenarios.registry())
        return self._scenarios

    def names(self) -> list[str]:
        return sorted(self._all())

    def get(self, name: str):
        try:
            return self._all()[name]
        except KeyError:
            raise UnknownScenario(name, self.names()) from None


def engine_version() -> str:
    from gelsweep.engine import __version__

    return __version__
