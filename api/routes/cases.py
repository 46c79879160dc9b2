"""/cases/{id}: one case with its parameters, status, error, metrics and series."""

from fastapi import APIRouter, HTTPException

from db.models import Case

from ..deps import SessionDep
from ..schemas import CasePublic

router = APIRouter(prefix="/cases", tags=["cases"])


def case_public(c: Case) -> CasePublic:
    base = CasePublic.model_validate(
        {**{k: getattr(c, k) for k in CasePublic.model_fields if k not in ("metrics", "series")},
         "metrics": c.result.metrics if c.result else {}, "series": c.result.series if c.result else {}})
    return base


@router.get("/{case_id}", response_model=CasePublic)
async def read_case(case_id: str, session: SessionDep):
    c = session.get(Case, case_id)
    if c is None:
        raise HTTPException(404, f"no case {case_id!r}")
    return case_public(c)
