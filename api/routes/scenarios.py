"""/scenarios: the engine's registry, with parameters, units and bounds."""

from fastapi import APIRouter, HTTPException

from ..deps import RegistryDep
from ..registry import UnknownScenario
from ..schemas import ScenarioPublic

router = APIRouter(prefix="/scenarios", tags=["scenarios"])


def scenario_public(s) -> ScenarioPublic:
    return ScenarioPublic(
        name=s.name,
        description=s.description,
        params=[p.describe() for p in s.params],
        series_columns={k: list(v) for k, v in (s.series_columns or {}).items()},
    )


@router.get("", response_model=list[ScenarioPublic])
async def list_scenarios(registry: RegistryDep):
    return [scenario_public(registry.get(n)) for n in registry.names()]


@router.get("/{name}", response_model=ScenarioPublic)
async def read_scenario(name: str, registry: RegistryDep):
    try:
        return scenario_public(registry.get(name))
    except UnknownScenario as exc:
        raise HTTPException(404, str(exc)) from None
