"""Study management: delete a study, queue its failed cases again (cancel is in studies.py).

Both are writes: with GELSWEEP_API_TOKEN set they need the bearer token (api/security.py
guards every method but GET/HEAD/OPTIONS).
"""

from __future__ import annotations

from fastapi import APIRouter

from ..deps import SessionDep, SettingsDep
from ..schemas import DeleteResult, RerunResult
from ..snapshots import SnapshotStore
from ..store import delete_study, rerun_failed
from .studies import get_study_or_404

router = APIRouter(prefix="/studies", tags=["studies"])


@router.delete(
    "/{study_id}",
    response_model=DeleteResult,
    summary="Delete Study",
    responses={200: {"description": "the study, its cases, their results and snapshot files are deleted"}},
)
def delete(study_id: str, session: SessionDep, settings: SettingsDep):
    study = get_study_or_404(session, study_id)
    n = delete_study(session, study)
    SnapshotStore.from_settings(settings).remove_study(study_id)  # after the commit: a failed delete keeps them
    return DeleteResult(id=study_id, deleted_cases=n)


@router.post(
    "/{study_id}/rerun",
    response_model=RerunResult,
    summary="Rerun Failed Cases",
    responses={200: {"description": "the study's failed cases are queued again (none: requeued 0)"}},
)
def rerun(study_id: str, session: SessionDep):
    study = get_study_or_404(session, study_id)
    n = rerun_failed(session, study)
    session.refresh(study)
    return RerunResult(id=study.id, status=study.status, requeued=n)
