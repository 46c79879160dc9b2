"""/studies: submit, list, inspect, cancel; the study's cases and its results.

Read routes are ``async def`` although their queries are synchronous: a SQLite read takes
about a millisecond, and running it on the event loop avoids the threadpool hops (and GIL
hand-overs) that cost more than the query under load (bench/api_latency.py: in-app p95
went from ~80 ms to ~5 ms). Writes, which may wait for SQLite's write lock, stay ``def``.
"""

from __future__ import annotations

import re
from typing import Literal

from fastapi import APIRouter, HTTPException, Query, Response
from fastapi.responses import JSONResponse, PlainTextResponse
from sqlalchemy import func, select

from gelsweep.db.models import Case, Study, StudyTag

from ..deps import RegistryDep, SessionDep, SettingsDep
from ..packings import resolve_and_count
from ..registry import UnknownScenario, engine_version
from ..schemas import (
    CancelResult,
    CasesPublic,
    CaseSummary,
    StudiesPublic,
    StudyCreated,
    StudyPublic,
    StudySummary,
    Table,
)
from ..spec import SpecError, StudySpec, expand
from ..store import cancel_study, case_counts, create_study, progress_and_eta
from ..tables import case_table, series_table, to_csv

router = APIRouter(prefix="/studies", tags=["studies"])
MAX_SKIP = 2**62  # OFFSET must fit the store's 64-bit integers (SQLite raised OverflowError: a 500)


def spec_error(exc: SpecError) -> JSONResponse:
    return JSONResponse(status_code=422, content={"detail": [dict(e, loc=["body", *e["loc"]]) for e in exc.errors]})


def validated_cases(spec: StudySpec, registry, settings):
    """The spec's scenario and expanded cases; raises SpecError (nothing is stored)."""
    try:
        scenario = registry.get(spec.scenario)
    except UnknownScenario as exc:
        raise SpecError.at(["scenario"], str(exc)) from None
    cases = expand(spec, scenario, settings.max_cases)
    resolve_and_count(spec, scenario, cases, settings)  # packings by content or name, particle limits
    return scenario, cases


@router.post(
    "",
    status_code=202,
    response_model=StudyCreated,
    responses={422: {"description": "invalid spec: detail[].loc names the field, msg the reason"}},
)
def submit_study(
    spec: StudySpec, response: Response, session: SessionDep, registry: RegistryDep, settings: SettingsDep
):
    try:
        scenario, cases = validated_cases(spec, registry, settings)
    except SpecError as exc:
        return spec_error(exc)
    study = create_study(session, spec, scenario, cases, engine_version())
    response.headers["Location"] = f"/studies/{study.id}"
    return StudyCreated(id=study.id, status=study.status, case_count=study.case_count, url=f"/studies/{study.id}")


@router.get("", response_model=StudiesPublic)
async def list_studies(
    session: SessionDep,
    settings: SettingsDep,
    status: str | None = None,
    scenario: str | None = None,
    tag: str | None = None,
    skip: int = Query(0, ge=0, le=MAX_SKIP),
    limit: int | None = Query(None, ge=1, le=1000),
):
    q = select(Study)
    if status:
        q = q.where(Study.status == status)
    if scenario:
        q = q.where(Study.scenario == scenario)
    if tag:
        q = q.where(Study.id.in_(select(StudyTag.study_id).where(StudyTag.tag == tag)))
    count = session.scalar(select(func.count()).select_from(q.subquery()))
    rows = session.scalars(
        q.order_by(Study.created_at.desc(), Study.id).offset(skip).limit(limit or settings.page_size)
    )
    return StudiesPublic(data=[summary(s) for s in rows], count=count)


def summary(s: Study) -> StudySummary:
    return StudySummary(
        id=s.id,
        name=s.name,
        scenario=s.scenario,
        status=s.status,
        case_count=s.case_count,
        tags=s.tag_names,
        created_at=s.created_at,
        finished_at=s.finished_at,
    )


def get_study_or_404(session, study_id: str) -> Study:
    study = session.get(Study, study_id)
    if study is None:
        raise HTTPException(404, f"no study {study_id!r}")
    return study


def study_public(session, study: Study) -> StudyPublic:
    counts = case_counts(session, study.id)
    progress, eta = progress_and_eta(session, study, counts)
    return StudyPublic(
        **summary(study).model_dump(),
        swept=study.swept,
        engine_version=study.engine_version,
        counts=counts,
        progress=progress,
        eta_s=eta,
        spec=study.spec,
    )


@router.get("/{study_id}", response_model=StudyPublic)
async def read_study(study_id: str, session: SessionDep):
    return study_public(session, get_study_or_404(session, study_id))


@router.post("/{study_id}/cancel", response_model=CancelResult)
def cancel(study_id: str, session: SessionDep):
    study = get_study_or_404(session, study_id)
    n = cancel_study(session, study)
    session.refresh(study)
    return CancelResult(id=study.id, status=study.status, cancelled=n)


@router.get("/{study_id}/cases", response_model=CasesPublic)
async def list_cases(
    study_id: str,
    session: SessionDep,
    settings: SettingsDep,
    status: str | None = None,
    skip: int = Query(0, ge=0, le=MAX_SKIP),
    limit: int | None = Query(None, ge=1, le=1000),
):
    get_study_or_404(session, study_id)
    q = select(Case).where(Case.study_id == study_id)
    if status:
        q = q.where(Case.status == status)
    count = session.scalar(select(func.count()).select_from(q.subquery()))
    rows = session.scalars(q.order_by(Case.index).offset(skip).limit(limit or settings.page_size))
    return CasesPublic(data=[CaseSummary.model_validate(c) for c in rows], count=count)


@router.get(
    "/{study_id}/results",
    response_model=Table,
    responses={
        200: {
            "content": {"text/csv": {}, "application/vnd.apache.parquet": {}},
            "description": "JSON table, or CSV with format=csv, Parquet with format=parquet",
        }
    },
)
async def results(
    study_id: str,
    session: SessionDep,
    registry: RegistryDep,
    format: Literal["json", "csv", "parquet"] = "json",
    table: str | None = None,
):
    study = get_study_or_404(session, study_id)
    try:
        scenario = registry.get(study.scenario)
    except UnknownScenario:
        scenario = None
    if table is None:
        out = case_table(session, study, scenario)
    else:
        known = dict(getattr(scenario, "series_columns", {}) or {})
        out = series_table(session, study, table, list(known.get(table, [])))
        if not out.rows and known and table not in known:
            raise HTTPException(404, f"scenario {study.scenario!r} has no table {table!r}; tables: {', '.join(known)}")
    if format == "csv":
        # header values are latin-1: a table name such as "\u0100" raised UnicodeEncodeError (a 500)
        name = re.sub(r"[^A-Za-z0-9._-]", "_", f"{study.id}-{out.table}.csv")
        return PlainTextResponse(
            to_csv(out), media_type="text/csv", headers={"Content-Disposition": f'attachment; filename="{name}"'}
        )
    if format == "parquet":
        from ..frames import to_parquet

        try:
            body = to_parquet(out)
        except ImportError as e:
            raise HTTPException(501, str(e)) from None
        name = re.sub(r"[^A-Za-z0-9._-]", "_", f"{study.id}-{out.table}.parquet")
        return Response(
            body,
            media_type="application/vnd.apache.parquet",
            headers={"Content-Disposition": f'attachment; filename="{name}"'},
        )
    return out
