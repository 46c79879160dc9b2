"""Server-rendered pages (Jinja2), their plots and the study page's live progress; no JavaScript build step.

Curves are SVG (matplotlib); metric plots are drawn in the browser by plotly.js (zoom, hover,
seed bands), loaded from the ``plotly`` package through /static/vendor/plotly (no CDN).

Pages are ``async def`` (fast reads, see routes/studies.py); plots render with matplotlib
for tens of milliseconds, so they stay ``def`` and run in the threadpool.
"""

from __future__ import annotations

import asyncio
import json
import threading
import time
from collections import OrderedDict
from pathlib import Path

from fastapi import APIRouter, HTTPException, Query, Request
from fastapi.responses import HTMLResponse, JSONResponse, RedirectResponse, Response, StreamingResponse
from fastapi.templating import Jinja2Templates
from sqlalchemy import select

from gelsweep.db.models import Case, Diagnosis, Study

from .. import compare, plots
from ..demo import DEMO_SPEC, DEMO_SUMMARY
from ..deps import RegistryDep, SessionDep, SettingsDep
from ..registry import UnknownScenario, engine_version
from ..snapshots import SnapshotStore, every_of
from ..spec import SpecError, StudySpec
from ..store import cancel_study, create_study, delete_study, rerun_failed
from ..tables import case_table, study_cases, unit_of
from .cases import snapshots_zip
from .diagnoses import diagnosis_public, finished_result, get_diagnosis_or_404
from .diagnoses import summary as diagnosis_summary
from .studies import get_study_or_404, study_public, summary, validated_cases

router = APIRouter(tags=["pages"], include_in_schema=False)
PAGE_ROWS = 500  # cases shown in a study page's table; the CSV has them all
templates = Jinja2Templates(directory=Path(__file__).parent.parent / "templates")
SVG = "image/svg+xml"


class _PlotCache:
    """Rendered plots by (study, what, finished-case count): a finished study renders once."""

    def __init__(self, size: int = 256):
        self.size, self.lock = size, threading.Lock()
        self.items: OrderedDict = OrderedDict()

    def get(self, key, render):
        with self.lock:
            if key in self.items:
                self.items.move_to_end(key)
                return self.items[key]
        value = render()
        with self.lock:
            self.items[key] = value
            while len(self.items) > self.size:
                self.items.popitem(last=False)
        return value


_cache = _PlotCache()


def _scenario(registry, name):
    try:
        return registry.get(name)
    except UnknownScenario:
        return None


@router.get("/", response_class=HTMLResponse)
async def index(request: Request, session: SessionDep, error: str | None = None):
    studies = session.scalars(select(Study).order_by(Study.created_at.desc()).limit(50))
    diagnoses = session.scalars(select(Diagnosis).order_by(Diagnosis.created_at.desc()).limit(20))
    return templates.TemplateResponse(
        request,
        "index.html",
        {
            "studies": [summary(s) for s in studies],
            "diagnoses": [diagnosis_summary(d) for d in diagnoses],
            "demo": DEMO_SPEC,
            "demo_summary": DEMO_SUMMARY,
            "error": error,
        },
    )


@router.post("/ui/demo", response_class=RedirectResponse, status_code=303)
def start_demo(session: SessionDep, registry: RegistryDep, settings: SettingsDep):
    spec = StudySpec.model_validate(DEMO_SPEC)
    try:
        scenario, cases = validated_cases(spec, registry, settings)
    except SpecError as exc:
        return RedirectResponse(f"/?error={exc}", status_code=303)
    study = create_study(session, spec, scenario, cases, engine_version())
    return RedirectResponse(f"/ui/studies/{study.id}", status_code=303)


@router.post("/ui/studies/{study_id}/cancel", response_class=RedirectResponse, status_code=303)
def cancel_from_page(study_id: str, session: SessionDep):
    cancel_study(session, get_study_or_404(session, study_id))
    return RedirectResponse(f"/ui/studies/{study_id}", status_code=303)


@router.post("/ui/studies/{study_id}/rerun", response_class=RedirectResponse, status_code=303)
def rerun_from_page(study_id: str, session: SessionDep):
    rerun_failed(session, get_study_or_404(session, study_id))
    return RedirectResponse(f"/ui/studies/{study_id}", status_code=303)


@router.post("/ui/studies/{study_id}/delete", response_class=RedirectResponse, status_code=303)
def delete_from_page(study_id: str, session: SessionDep, settings: SettingsDep):
    delete_study(session, get_study_or_404(session, study_id))
    SnapshotStore.from_settings(settings).remove_study(study_id)
    return RedirectResponse("/", status_code=303)


RUNNING = ("queued", "running")


def _progress_event(session, study_id: str) -> dict:
    """What the study page updates live: status, counts, progress [-], ETA [s] and finished cases."""
    study = session.get(Study, study_id)
    if study is None:
        return {"id": study_id, "status": "deleted"}
    info = study_public(session, study)
    return {
        "id": study.id,
        "status": info.status,
        "counts": info.counts,
        "progress": info.progress,
        "eta_s": info.eta_s,
        "finished": sum(info.counts[k] for k in ("done", "failed", "cancelled")),
    }


@router.get("/ui/studies/{study_id}/events")
async def study_events(study_id: str, request: Request, session: SessionDep, settings: SettingsDep):
    """Server-sent events: the study's progress each time it changes, read every ``events_poll_s``;
    an ``end`` event once the study is no longer queued or running (or was deleted), after which
    the stream closes. A stream lives at most ``events_max_s``; the browser's EventSource then
    reconnects by itself (after ``retry`` ms), so one connection is never held for good."""
    get_study_or_404(session, study_id)
    session.close()  # each poll below takes a fresh session: a long-lived one would see a stale snapshot
    db, poll, lifetime = request.app.state.db, settings.events_poll_s, settings.events_max_s

    async def stream():
        t0, last = time.monotonic(), None
        yield f"retry: {int(1000 * max(poll, 1.0))}\n\n"
        while True:
            with db.session() as s:
                event = _progress_event(s, study_id)
            data = json.dumps(event, separators=(",", ":"))
            if event["status"] not in RUNNING:
                yield f"event: end\ndata: {data}\n\n"
                return
            yield f"data: {data}\n\n" if data != last else ": unchanged\n\n"  # a comment keeps proxies from timing out
            last = data
            if time.monotonic() - t0 + poll > lifetime or await request.is_disconnected():
                return
            await asyncio.sleep(poll)

    return StreamingResponse(
        stream(), media_type="text/event-stream", headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"}
    )


def _units(registry, scenario_name: str) -> dict[str, str]:
    scenario = _scenario(registry, scenario_name)
    return {p.name: p.unit for p in scenario.params} if scenario else {}


@router.get("/ui/studies/{study_id}/metrics.json")
async def study_metrics_data(study_id: str, session: SessionDep, registry: RegistryDep):
    """Every plotted metric of the study against its first swept parameter, with the seed spread (api/compare.py)."""
    study = get_study_or_404(session, study_id)
    cases = study_cases(session, study, status="done")
    x = study.swept[0] if study.swept else None
    names = plots.plot_metrics(study.scenario, compare.numeric_metrics(cases))
    return {
        "x": x or "case index",
        "x_unit": _units(registry, study.scenario).get(x, "-") if x else "-",
        "seeds": study.spec.get("seeds", 1),
        "metrics": [{"name": m, "unit": unit_of(m), "lines": compare.metric_lines(study, cases, m, x)} for m in names],
    }


COMPARE_STUDIES = 200  # studies offered on the comparison page (newest first)


def _compare_choices(session, chosen: list[Study]) -> tuple[list[str], list[str]]:
    """Metrics and parameters to offer for the chosen studies: numeric metrics of their done cases,
    and their swept parameters (then every numeric parameter of their cases)."""
    metrics: list[str] = []
    params: list[str] = []
    for st in chosen:
        cases = study_cases(session, st, status="done")
        metrics += [m for m in compare.numeric_metrics(cases) if m not in metrics and m not in plots.SKIP_METRICS]
        params += [p for p in st.swept if p not in params]
    for st in chosen:
        first = session.scalars(select(Case).where(Case.study_id == st.id).limit(1)).first()
        for p, v in (first.params if first else {}).items():
            if p not in params and isinstance(v, (int, float)) and not isinstance(v, bool):
                params.append(p)
    return metrics, params


def _chosen(session, ids: list[str]) -> list[Study]:
    out = []
    for sid in dict.fromkeys(ids):
        st = session.get(Study, sid)
        if st is not None:
            out.append(st)
    return out


@router.get("/ui/compare", response_class=HTMLResponse)
async def compare_page(
    request: Request,
    session: SessionDep,
    registry: RegistryDep,
    study: list[str] = Query(default=[]),
    metric: str | None = None,
    param: str | None = None,
):
    """Several studies' metric against a parameter on one plot, each with its seed band, and their cases' table."""
    chosen = _chosen(session, study)
    metrics, params = _compare_choices(session, chosen)
    metric = (
        metric
        if metric in metrics
        else next(
            (m for st in chosen for m in plots.plot_metrics(st.scenario, metrics)), metrics[0] if metrics else None
        )
    )
    param = param if param in params else (params[0] if params else None)
    rows = []
    for st in chosen:
        for c in study_cases(session, st):
            value = (c.result.metrics or {}).get(metric) if c.result and metric else None
            rows.append({"study": st, "case": c, "x": c.params.get(param) if param else c.index, "y": value})
    offered = session.scalars(select(Study).order_by(Study.created_at.desc()).limit(COMPARE_STUDIES)).all()
    units = {}
    for st in chosen:
        units.update(_units(registry, st.scenario))
    return templates.TemplateResponse(
        request,
        "compare.html",
        {
            "offered": [summary(s) for s in offered],
            "chosen": [s.id for s in chosen],
            "metrics": metrics,
            "params": params,
            "metric": metric,
            "param": param,
            "rows": rows[: PAGE_ROWS * 4],
            "hidden": max(0, len(rows) - PAGE_ROWS * 4),
            "param_unit": units.get(param, "-") if param else "-",
            "metric_unit": unit_of(metric or ""),
            "running": False,
        },
    )


@router.get("/ui/compare/data.json")
async def compare_data(
    session: SessionDep,
    registry: RegistryDep,
    study: list[str] = Query(default=[]),
    metric: str = Query(..., min_length=1),
    param: str | None = None,
):
    """The comparison plot's data: per study, its lines of ``metric`` against ``param`` with the seed spread."""
    chosen = _chosen(session, study)
    units = {}
    for st in chosen:
        units.update(_units(registry, st.scenario))
    out = [
        {
            "id": st.id,
            "name": st.name or st.id,
            "seeds": st.spec.get("seeds", 1),
            "lines": compare.metric_lines(st, study_cases(session, st, status="done"), metric, param),
        }
        for st in chosen
    ]
    return JSONResponse(
        {
            "metric": metric,
            "unit": unit_of(metric),
            "param": param or "case index",
            "param_unit": units.get(param, "-") if param else "-",
            "studies": out,
        }
    )


def _view(session, registry, study: Study):
    scenario = _scenario(registry, study.scenario)
    table = case_table(session, study, scenario)
    swept = set(study.swept)
    fixed = {"case_id", "status", "cached", "seed"}
    params = {p.name for p in scenario.params} if scenario else set(table.rows[0]) if table.rows else set()
    shown = [c for c in table.columns if c.name in fixed or c.name in swept or c.name not in params]
    shown = [c for c in shown if c.name not in plots.SKIP_METRICS]
    return scenario, table, shown


FAILURES_SHOWN = 10  # distinct failure reasons listed on a study page; the CSV and JSON have every case


def failures(session, study: Study) -> list[tuple[str, int, str]]:
    """The study's failed cases grouped by reason, most frequent first: (reason, count, first case id)."""
    from sqlalchemy import func

    rows = session.execute(
        select(Case.error, func.count(), func.min(Case.id))
        .where(Case.study_id == study.id, Case.status == "failed")
        .group_by(Case.error)
        .order_by(func.count().desc(), func.min(Case.id))
        .limit(FAILURES_SHOWN)
    ).all()
    return [(error or "no reason recorded", n, first) for error, n, first in rows]


def _empty_text(counts: dict[str, int], status: str) -> str:
    """What a plot says when it has nothing to draw: why, once the study has finished."""
    if status in ("queued", "running"):
        return "no curves yet"
    total = sum(counts.values())
    if counts.get("failed"):
        return f"no curves: {counts['failed']} of {total} cases failed (reasons on the page)"
    if counts.get("cancelled"):
        return f"no curves: {counts['cancelled']} of {total} cases cancelled"
    return "no curves: no case has one"


def _study_loading(study: Study) -> str | None:
    """``shear`` when the study's tests are shear tests (curves: γ against τ)."""
    base = (study.spec or {}).get("base") or {}
    swept = (study.spec or {}).get("sweep") or {}
    values = set(swept.get("loading") or [base.get("loading", "compression")])
    return "shear" if values == {"shear"} else None


@router.get("/ui/studies/{study_id}", response_class=HTMLResponse)
async def study_page(study_id: str, request: Request, session: SessionDep, registry: RegistryDep):
    study = get_study_or_404(session, study_id)
    info = study_public(session, study)
    scenario, table, shown = _view(session, registry, study)
    series = list(getattr(scenario, "series_columns", {}) or {})
    finished = sum(info.counts[s] for s in ("done", "failed", "cancelled"))
    return templates.TemplateResponse(
        request,
        "study.html",
        {
            "s": info,
            "rows": table.rows[:PAGE_ROWS],
            "hidden": max(0, len(table.rows) - PAGE_ROWS),
            "columns": shown,
            "version": finished,
            "series": series,
            "failures": failures(session, study),
            "running": info.status in ("queued", "running"),
            "live": True,
        },
    )


def _curve_axes(scenario, study: Study, session):
    if study.scenario in plots.PREFERRED_CURVES:
        return plots.PREFERRED_CURVES[study.scenario]
    cols = dict(getattr(scenario, "series_columns", {}) or {})
    for name, c in cols.items():
        if len(c) >= 2:
            return name, c[0], c[1]
    first = session.scalars(select(Case).where(Case.study_id == study.id, Case.status == "done").limit(1)).first()
    for name, s in ((first.result.series if first and first.result else {}) or {}).items():
        if len(s) >= 2:
            a, b = list(s)[:2]
            return name, a, b
    return None, None, None


def _fmt(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _legend(case: Case, swept: list[str], many_seeds: bool) -> str:
    parts = [f"{p}={_fmt(case.params.get(p))}" for p in swept]
    if many_seeds:
        parts.append(f"seed {case.seed}")
    return ", ".join(parts) or case.id


@router.get("/ui/studies/{study_id}/curves.svg", response_class=Response)
def study_curves(study_id: str, session: SessionDep, registry: RegistryDep, v: int = 0):
    study = get_study_or_404(session, study_id)
    scenario = _scenario(registry, study.scenario)

    def render():
        series, x, y = _curve_axes(scenario, study, session)
        # every case with a curve: a compression case that failed while loading keeps its curve to the failure
        cases = study_cases(session, study, with_series=True)
        many = study.spec.get("seeds", 1) > 1
        curves = [
            (
                _legend(c, study.swept, many) + (" (failed)" if c.status == "failed" else ""),
                c.result.series[series],
                c.status == "failed",
            )
            for c in cases
            if c.result and series and (c.result.series or {}).get(series)
        ]
        counts = {k: sum(c.status == k for c in cases) for k in ("done", "failed", "cancelled", "queued", "running")}
        return plots.curves_svg(
            curves,
            x or "x",
            y or "y",
            unit_of(x or ""),
            unit_of(y or ""),
            series or "no series",
            loading=_study_loading(study),
            empty=_empty_text(counts, study.status),
        )

    key = (
        study.id,
        "curves",
        _count(session, study, "done", "failed"),
        _count(session, study, "cancelled"),
        study.status,
    )
    return Response(_cache.get(key, render), media_type=SVG)


@router.get("/ui/studies/{study_id}/metrics.svg", response_class=Response)
def study_metrics(study_id: str, session: SessionDep, registry: RegistryDep, v: int = 0):
    study = get_study_or_404(session, study_id)

    def render():
        cases = study_cases(session, study, status="done")
        x = study.swept[0] if study.swept else None
        scenario = _scenario(registry, study.scenario)
        x_unit = next((p.unit for p in scenario.params if p.name == x), "-") if scenario and x else "-"
        numeric = []
        for c in cases:
            for m, val in (c.result.metrics if c.result else {}).items():
                if isinstance(val, (int, float)) and not isinstance(val, bool) and m not in numeric:
                    numeric.append(m)
        names = plots.plot_metrics(study.scenario, numeric)
        others = study.swept[1:]  # one line per combination of the other swept values
        points: dict[str, dict[str, list]] = {m: {} for m in names}
        for c in cases:
            xv = c.params.get(x) if x else c.index
            if not isinstance(xv, (int, float)) or isinstance(xv, bool):
                continue
            group = ", ".join(f"{o}={_fmt(c.params.get(o))}" for o in others)
            for m in names:
                val = (c.result.metrics if c.result else {}).get(m)
                if isinstance(val, (int, float)) and not isinstance(val, bool):
                    points[m].setdefault(group, []).append((float(xv), float(val)))
        counts = {k: _count(session, study, k) for k in ("done", "failed", "cancelled")}
        empty = _empty_text(counts, study.status).replace("no curves", "no results")
        return plots.metrics_svg(
            points,
            x or "case index",
            x_unit,
            {m: unit_of(m) for m in names},
            loading=_study_loading(study),
            empty=empty,
        )

    key = (
        study.id,
        "metrics",
        _count(session, study, "done"),
        _count(session, study, "failed", "cancelled"),
        study.status,
    )
    return Response(_cache.get(key, render), media_type=SVG)


def _count(session, study, *statuses: str) -> int:
    """How many of the study's cases have one of ``statuses`` (a plot's cache key: a case finishes once)."""
    from sqlalchemy import func

    return session.scalar(select(func.count()).where(Case.study_id == study.id, Case.status.in_(statuses)))


@router.get("/ui/cases/{case_id}", response_class=HTMLResponse)
async def case_page(case_id: str, request: Request, session: SessionDep, registry: RegistryDep, settings: SettingsDep):
    c = session.get(Case, case_id)
    if c is None:
        raise HTTPException(404, f"no case {case_id!r}")
    snapshots = None  # a study that did not ask for snapshots: nothing said about them
    if every_of(c.study.spec):
        try:
            snapshots_zip(session, settings, c.id)
            snapshots = {"url": f"/cases/{c.id}/snapshots.zip"}
        except HTTPException as e:  # not finished, or not kept: say why
            snapshots = {"why": e.detail}
    scenario = _scenario(registry, c.scenario)
    units = {p.name: p.unit for p in scenario.params} if scenario else {}
    params = [(k, v, units.get(k, "")) for k, v in c.params.items()]
    metrics = [(k, v, unit_of(k)) for k, v in (c.result.metrics if c.result else {}).items()]
    series = list((c.result.series if c.result else {}) or {})
    return templates.TemplateResponse(
        request,
        "case.html",
        {
            "c": c,
            "params": params,
            "metrics": metrics,
            "series": series,
            "snapshots": snapshots,
            "running": c.status in ("queued", "running"),
        },
    )


@router.get("/ui/cases/{case_id}/{series}.svg", response_class=Response)
def case_plot(case_id: str, series: str, session: SessionDep):
    c = session.get(Case, case_id)
    s = (c.result.series or {}).get(series) if c is not None and c.result else None
    if c is None or not s or len(s) < 2:
        raise HTTPException(404, f"no series {series!r} for case {case_id!r}")
    x, y = list(s)[:2]
    loading = "shear" if c.params.get("loading") == "shear" else None
    return Response(
        plots.curves_svg([(c.id, s, c.status == "failed")], x, y, unit_of(x), unit_of(y), series, loading=loading),
        media_type=SVG,
    )


@router.get("/ui/diagnoses/{diagnosis_id}", response_class=HTMLResponse)
async def diagnosis_page(diagnosis_id: str, request: Request, session: SessionDep):
    d = diagnosis_public(get_diagnosis_or_404(session, diagnosis_id, Diagnosis.result))
    r = d.result or {}
    candidates = [c for c in (r.get("candidates") or []) if isinstance(c, dict)]
    patterns = [p for p in (r.get("patterns") or []) if isinstance(p, dict)]
    scalars = [(k, r.get(k), unit_of(k)) for k in ("baseline_error", "extended_error", "heldout_gain") if k in r]
    # the cause's parameters, or the baseline's when none is named, each with its 90 % interval
    base = r.get("baseline")
    shown = r.get("parameters") or (base.get("parameters") if isinstance(base, dict) else None) or {}
    iv = r.get("intervals")
    intervals: dict = iv if isinstance(iv, dict) else {}
    parameters = [(k, v, unit_of(k), intervals.get(k)) for k, v in shown.items()] if isinstance(shown, dict) else []
    return templates.TemplateResponse(
        request,
        "diagnosis.html",
        {
            "d": d,
            "candidates": candidates,
            "patterns": patterns,
            "scalars": scalars,
            "parameters": parameters,
            "has_curves": bool(r.get("curves")),
            "running": d.status in ("queued", "running"),
        },
    )


@router.get("/ui/diagnoses/{diagnosis_id}/curves.svg", response_class=Response)
def diagnosis_curves(diagnosis_id: str, session: SessionDep):
    """Measured (dots-free lines), baseline and extended model curves of every test, stress against strain."""
    d = finished_result(session, diagnosis_id)

    def render():
        lines = []
        for c in d.result.get("curves") or []:
            if not isinstance(c, dict) or not isinstance(c.get("strain"), list):
                continue
            for col, what in (("measured_Pa", "measured"), ("baseline_Pa", "baseline"), ("extended_Pa", "extended")):
                ys = c.get(col)
                if isinstance(ys, list) and any(y is not None for y in ys):
                    pts = [(x, y) for x, y in zip(c["strain"], ys) if x is not None and y is not None]
                    lines.append(
                        (
                            f"{c.get('test_id', '?')} {what}",
                            {"strain": [x for x, _ in pts], "stress_Pa": [y for _, y in pts]},
                        )
                    )
        return plots.curves_svg(lines, "strain", "stress_Pa", "-", "Pa", "measured and model curves")

    return Response(_cache.get((d.id, "diagnosis-curves", str(d.finished_at)), render), media_type=SVG)
