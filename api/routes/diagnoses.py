"""/diagnoses: submit measured curves for a diagnosis, list, inspect; its report, files and curves.

A submission is checked at once with the engine's own parser and options (422 naming the
field) and stored queued; an idle worker runs it (api/worker.py). The report is written by
the worker with ``write_report`` and stored as files; ``/report`` renders its report.md.
Reads are ``async def`` like the studies' (see routes/studies.py); the submission is ``def``.
"""

from __future__ import annotations

import csv
import io
import re
from pathlib import Path

from fastapi import APIRouter, HTTPException, Query, Request, Response
from fastapi.responses import HTMLResponse, JSONResponse, PlainTextResponse
from fastapi.templating import Jinja2Templates
from sqlalchemy import func, select
from sqlalchemy.orm import undefer

from gelsweep.db.models import Diagnosis, DiagnosisFile, DiagnosisStatus
from gelsweep.engine.jsonsafe import plain

from ..deps import SessionDep, SettingsDep
from ..diagnosis import MEDIA_TYPES, EngineMissing, UploadError, measured_json, parse_options, parse_upload
from ..registry import engine_version
from ..reports import render_markdown
from ..schemas import DiagnosesPublic, DiagnosisCreated, DiagnosisPublic, DiagnosisSummary
from ..spec import DiagnosisRequest
from ..store import create_diagnosis
from ..tables import header, unit_of

router = APIRouter(prefix="/diagnoses", tags=["diagnoses"])
templates = Jinja2Templates(directory=Path(__file__).parent.parent / "templates")
MAX_SKIP = 2**62
CURVE_COLUMNS = ("strain", "measured_Pa", "baseline_Pa", "extended_Pa")


def links(did: str) -> dict[str, str]:
    return {
        "self": f"/diagnoses/{did}",
        "page": f"/ui/diagnoses/{did}",
        "report": f"/diagnoses/{did}/report",
        "curves": f"/diagnoses/{did}/curves.csv",
        "measured": f"/diagnoses/{did}/measured",
    }


def upload_error(errors: list[UploadError]) -> JSONResponse:
    return JSONResponse(
        status_code=422,
        content={
            "detail": [
                {"loc": ["body", *e.loc], "msg": e.msg, "type": "value_error", **({"ctx": e.ctx} if e.ctx else {})}
                for e in errors
            ]
        },
    )


@router.post(
    "",
    status_code=201,
    response_model=DiagnosisCreated,
    responses={
        422: {"description": "invalid options or measured data: detail[].loc names the field, msg the reason"},
        503: {"description": "the diagnosis engine is not installed on this server"},
    },
)
def submit_diagnosis(body: DiagnosisRequest, response: Response, session: SessionDep):
    """Check the measured curves and options with the engine, store the diagnosis queued."""
    errors, measured, options = [], None, None
    try:
        try:
            options = parse_options(body.options)
        except UploadError as e:
            errors.append(e)
        try:
            measured = parse_upload(body.measured.format, body.measured.text, body.measured.source)
        except UploadError as e:
            errors.append(e)
    except EngineMissing as exc:
        raise HTTPException(503, str(exc)) from None
    if errors:
        return upload_error(errors)
    d = create_diagnosis(
        session,
        options=plain(options.to_json()),  # type: ignore[union-attr]  # parsed: no error was collected
        measured=measured_json(measured),
        fmt=body.measured.format,
        text=body.measured.text,
        source=body.measured.source,
        device=body.device,
        engine_version=engine_version(),
    )
    response.headers["Location"] = f"/diagnoses/{d.id}"
    return DiagnosisCreated(id=d.id, status=d.status, links=links(d.id))


def summary(d: Diagnosis) -> DiagnosisSummary:
    return DiagnosisSummary(
        id=d.id,
        status=d.status,
        progress=d.progress,
        progress_message=d.progress_message or "",
        cause=d.cause,
        source=d.measured_source,
        device=d.device,
        attempts=d.attempts,
        created_at=d.created_at,
        finished_at=d.finished_at,
    )


@router.get("", response_model=DiagnosesPublic)
async def list_diagnoses(
    session: SessionDep,
    settings: SettingsDep,
    status: str | None = None,
    skip: int = Query(0, ge=0, le=MAX_SKIP),
    limit: int | None = Query(None, ge=1, le=1000),
):
    q = select(Diagnosis)
    if status:
        q = q.where(Diagnosis.status == status)
    count = session.scalar(select(func.count()).select_from(q.subquery()))
    rows = session.scalars(
        q.order_by(Diagnosis.created_at.desc(), Diagnosis.id).offset(skip).limit(limit or settings.page_size)
    )
    return DiagnosesPublic(data=[summary(d) for d in rows], count=count)


def get_diagnosis_or_404(session, diagnosis_id: str, *undeferred) -> Diagnosis:
    q = select(Diagnosis).where(Diagnosis.id == diagnosis_id)
    if undeferred:
        q = q.options(*[undefer(c) for c in undeferred])
    d = session.scalars(q).first()
    if d is None:
        raise HTTPException(404, f"no diagnosis {diagnosis_id!r}")
    return d


def diagnosis_public(d: Diagnosis) -> DiagnosisPublic:
    """The record; ``d.result`` must be loaded (it is deferred)."""
    return DiagnosisPublic(
        **summary(d).model_dump(),
        engine_version=d.engine_version,
        measured_format=d.measured_format,
        options=d.options,
        result=d.result if d.status == DiagnosisStatus.done.value else None,
        error=d.error,
        report_error=d.report_error,
        report_files=[f.name for f in d.files],
        lease_owner=d.lease_owner,
        heartbeat_at=d.heartbeat_at,
        started_at=d.started_at,
        updated_at=d.updated_at,
        wall_time_s=d.wall_time_s,
        links=links(d.id),
    )


@router.get("/{diagnosis_id}", response_model=DiagnosisPublic)
async def read_diagnosis(diagnosis_id: str, session: SessionDep):
    """Status, progress, options; the result when done, the error when failed."""
    return diagnosis_public(get_diagnosis_or_404(session, diagnosis_id, Diagnosis.result))


@router.get("/{diagnosis_id}/measured")
async def read_measured(diagnosis_id: str, session: SessionDep) -> dict:
    """The measured curves as stored: the engine's MeasuredSet.to_json(), SI units."""
    return get_diagnosis_or_404(session, diagnosis_id, Diagnosis.measured).measured


def finished_result(session, diagnosis_id: str) -> Diagnosis:
    d = get_diagnosis_or_404(session, diagnosis_id, Diagnosis.result)
    if d.status != DiagnosisStatus.done.value or d.result is None:
        why = f": {d.error}" if d.error else ""
        raise HTTPException(409, f"diagnosis {d.id} is {d.status}{why}; its result comes when it is done")
    return d


def curves_csv(result: dict) -> str:
    """One row per point of every test: test_id, strain [-], measured_Pa, baseline_Pa, extended_Pa."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["test_id", *(header(c, unit_of(c), unit_of(c) != "-") for c in CURVE_COLUMNS)])
    for curve in result.get("curves") or []:
        if not isinstance(curve, dict):
            continue
        cols: list[list] = [v if isinstance(v := curve.get(c), list) else [] for c in CURVE_COLUMNS]
        for i in range(max((len(c) for c in cols), default=0)):
            w.writerow([curve.get("test_id", ""), *("" if i >= len(c) or c[i] is None else c[i] for c in cols)])
    return buf.getvalue()


@router.get(
    "/{diagnosis_id}/curves.csv",
    response_class=PlainTextResponse,
    responses={
        200: {"content": {"text/csv": {}}, "description": "measured, baseline and extended curves"},
        409: {"description": "not done yet (or failed)"},
    },
)
async def curves(diagnosis_id: str, session: SessionDep):
    d = finished_result(session, diagnosis_id)
    return PlainTextResponse(
        curves_csv(d.result),  # type: ignore[arg-type]  # finished_result refuses a missing result
        media_type="text/csv",
        headers={"Content-Disposition": f'attachment; filename="{d.id}-curves.csv"'},
    )


def file_url(did: str, name: str) -> str:
    return f"/diagnoses/{did}/files/{name}"


@router.get(
    "/{diagnosis_id}/report", response_class=HTMLResponse, responses={409: {"description": "not done yet (or failed)"}}
)
async def report(diagnosis_id: str, request: Request, session: SessionDep):
    """report.md as an HTML page, its plots shown from the stored files."""
    d = finished_result(session, diagnosis_id)
    names = {f.name for f in d.files}
    md = session.scalar(
        select(DiagnosisFile.content).where(DiagnosisFile.diagnosis_id == d.id, DiagnosisFile.name == "report.md")
    )
    body = None
    if md is not None:
        body = render_markdown(md.decode("utf-8", "replace"), lambda n: file_url(d.id, n) if n in names else None)
    return templates.TemplateResponse(
        request,
        "report.html",
        {
            "d": summary(d),
            "report_html": body,
            "report_error": d.report_error,
            "files": [(f.name, file_url(d.id, f.name), f.size) for f in d.files],
            "links": links(d.id),
        },
    )


@router.get(
    "/{diagnosis_id}/files/{name:path}",
    response_class=Response,
    responses={
        200: {
            "content": {t.split(";")[0]: {} for t in (*MEDIA_TYPES.values(), "application/octet-stream")},
            "description": "one file of the report, as write_report wrote it",
        }
    },
)
async def report_file(diagnosis_id: str, name: str, session: SessionDep):
    f = session.scalars(
        select(DiagnosisFile)
        .where(DiagnosisFile.diagnosis_id == diagnosis_id, DiagnosisFile.name == name)
        .options(undefer(DiagnosisFile.content))
    ).first()
    if f is None:
        get_diagnosis_or_404(session, diagnosis_id)
        raise HTTPException(404, f"diagnosis {diagnosis_id!r} has no file {name!r}")
    safe = re.sub(r"[^A-Za-z0-9._-]", "_", Path(name).name)
    return Response(
        f.content,
        media_type=f.media_type,
        headers={"Content-Disposition": f'inline; filename="{safe}"', "X-Content-Type-Options": "nosniff"},
    )
