"""/health: liveness, the store, and the in-process worker's counters."""

from fastapi import APIRouter, Request
from sqlalchemy import text

from ..deps import SessionDep
from ..registry import engine_version
from ..schemas import Health

router = APIRouter(tags=["health"])


@router.get("/health", response_model=Health)
async def health(request: Request, session: SessionDep):
    session.execute(text("select 1"))
    worker = getattr(request.app.state, "worker", None)
    url = request.app.state.db.engine.url
    return Health(status="ok", engine_version=engine_version(), database=url.get_backend_name(),
                  worker=worker.stats.as_dict() if worker else None)
