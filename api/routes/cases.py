"""/cases/{id}: one case with its parameters, status, error, metrics and series; its snapshots' zip."""

from fastapi import APIRouter, HTTPException
from fastapi.responses import FileResponse

from gelsweep.db.models import Case, Study

from ..deps import SessionDep, SettingsDep
from ..schemas import CasePublic
from ..snapshots import SnapshotStore, every_of

router = APIRouter(prefix="/cases", tags=["cases"])


def case_public(c: Case) -> CasePublic:
    base = CasePublic.model_validate(
        {
            **{k: getattr(c, k) for k in CasePublic.model_fields if k not in ("metrics", "series")},
            "metrics": c.result.metrics if c.result else {},
            "series": c.result.series if c.result else {},
        }
    )
    return base


@router.get("/{case_id}", response_model=CasePublic)
async def read_case(case_id: str, session: SessionDep):
    c = session.get(Case, case_id)
    if c is None:
        raise HTTPException(404, f"no case {case_id!r}")
    return case_public(c)


def snapshots_zip(session, settings, case_id: str):
    """(the case, the path of its snapshots' zip), or HTTPException 404 saying why there is none."""
    c = session.get(Case, case_id)
    if c is None:
        raise HTTPException(404, f"no case {case_id!r}")
    study = session.get(Study, c.study_id)
    if not every_of(study.spec if study else None):
        raise HTTPException(
            404, f"case {c.id} has no snapshots: its study did not ask for them (spec field `snapshots`: 0)"
        )
    if c.status in ("queued", "running"):
        raise HTTPException(404, f"case {c.id} has no snapshots yet: it is {c.status}")
    if c.status == "cancelled":
        raise HTTPException(404, f"case {c.id} has no snapshots: it was cancelled")
    store = SnapshotStore.from_settings(settings)
    path = store.zip_path(c.study_id, c.id)
    if not path.is_file():
        why = store.not_kept(c.study_id, c.id) or "its files are not in the service's snapshot folder"
        raise HTTPException(404, f"case {c.id} kept no snapshots: {why}")
    return c, path


@router.get(
    "/{case_id}/snapshots.zip",
    response_class=FileResponse,
    summary="Case Snapshots",
    responses={
        200: {
            "content": {"application/zip": {}},
            "description": "the case's VTK snapshots: particles.pvd (the time series, open it in "
            "ParaView) and its particles_NNNNN.vtu files",
        },
        404: {
            "description": "no such case, or it has no snapshots: detail says why (its study did "
            "not ask for them, it has not finished, or they were over the size limit)"
        },
    },
)
def case_snapshots(case_id: str, session: SessionDep, settings: SettingsDep):
    c, path = snapshots_zip(session, settings, case_id)
    return FileResponse(path, media_type="application/zip", filename=f"{c.id}-snapshots.zip")
