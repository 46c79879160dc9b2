"""The FastAPI app factory: ``create_app(settings, registry, start_worker)``."""

from __future__ import annotations

import logging
import time
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match

from gelsweep.db import Database

from .outage import OUTAGES, store_outage
from .registry import Registry
from .security import READ_METHODS, AccessControl, configured_token
from .settings import Settings

log = logging.getLogger("gelsweep.api")


class ServerTiming:
    """Adds ``Server-Timing: app;dur=<ms>`` (time inside the app, queueing excluded) to every response."""

    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        t0 = time.perf_counter()

        async def timed_send(message):
            if message["type"] == "http.response.start":
                ms = 1000 * (time.perf_counter() - t0)
                message = {
                    **message,
                    "headers": [*message.get("headers", []), (b"server-timing", f"app;dur={ms:.2f}".encode())],
                }
            await send(message)

        await self.app(scope, receive, timed_send)


def create_app(
    settings: Settings | None = None, registry: Registry | None = None, start_worker: bool | None = None
) -> FastAPI:
    """The API and pages; with ``start_worker`` (default: settings.worker) an in-process worker runs too."""
    from fastapi_offline import FastAPIOffline

    from .routes import cases, diagnoses, health, manage, pages, scenarios, studies

    settings = settings or Settings()
    registry = registry or Registry()
    run_worker = settings.worker if start_worker is None else start_worker

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        app.state.db = Database(settings.database_url)  # migrations applied here
        app.state.worker = None
        if run_worker:
            from .worker import Worker

            app.state.worker = Worker(app.state.db, settings, registry)
            app.state.worker.start()
            log.info("in-process worker %s started (device %s)", settings.worker_id, settings.device)
        yield
        if app.state.worker is not None:
            app.state.worker.stop()
        app.state.db.dispose()

    # /docs and /redoc with Swagger UI's and ReDoc's assets served from the fastapi-offline
    # package (FastAPI's own pages load them from a CDN: blank without internet)
    app = FastAPIOffline(
        title="gelsweep",
        summary="Parametric DEM sweeps of hydrogel bioinks",
        lifespan=lifespan,
        static_url="/static/docs",
        swagger_ui_parameters={"validatorUrl": None},
    )  # no badge from validator.swagger.io
    app.state.settings = settings
    app.state.registry = registry
    app.add_exception_handler(RequestValidationError, validation_error)  # type: ignore[arg-type]  # Starlette types handlers for Exception only; these take its subclasses
    for error in OUTAGES:
        app.add_exception_handler(error, store_outage)
    app.add_exception_handler(StarletteHTTPException, http_error)  # type: ignore[arg-type]  # Starlette types handlers for Exception only; these take its subclasses
    # 401 without the token (for a method the path serves: others get their 405), 413 over the size limit
    app.add_middleware(AccessControl, settings=settings, methods=lambda scope: allowed_methods(app, scope))
    app.add_middleware(ServerTiming)
    _document(app, registry, bearer=bool(configured_token(settings)), reads_too=settings.read_requires_token)
    for module in (studies, manage, cases, diagnoses, scenarios, health, pages):
        app.include_router(module.router)
    app.mount("/static/vendor/plotly", StaticFiles(directory=plotly_assets()), name="plotly")
    # resolved: an editable install in strict mode links each file, and StaticFiles refuses a
    # file whose real path is outside its folder
    app.mount("/static", StaticFiles(directory=Path(__file__).resolve().with_name("static")), name="static")
    return app


def plotly_assets() -> Path:
    """The folder holding the ``plotly`` package's bundled plotly.min.js, found without importing
    plotly (the pages load it from here: no CDN, so they work offline)."""
    import importlib.util

    spec = importlib.util.find_spec("plotly")
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError("the pages need the plotly package (pip install plotly)")
    return Path(next(iter(spec.submodule_search_locations))) / "package_data"


def _printable(value):
    """``value`` with every text made encodable (a lone surrogate becomes the escape ``\\ud800``)."""
    if isinstance(value, str):
        return value.encode("utf-8", "backslashreplace").decode("utf-8")
    if isinstance(value, dict):
        return {_printable(k): _printable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_printable(v) for v in value]
    return value


async def validation_error(request: Request, exc: RequestValidationError) -> JSONResponse:
    """FastAPI's 422, with the rejected input made encodable: a lone surrogate echoed back was a 500."""
    from .spec import LoneSurrogate

    errors = []
    for e in exc.errors():
        cause = (e.get("ctx") or {}).get("error")
        if isinstance(cause, LoneSurrogate):  # raised for the whole body: point at the text itself
            e = {"type": "value_error", "loc": [*e["loc"], *cause.loc], "msg": str(cause)}
        errors.append(e)
    return JSONResponse(status_code=422, content={"detail": _printable(jsonable_encoder(errors))})


def allowed_methods(app: FastAPI, scope) -> set[str]:
    """Every method some route serves at this path (empty: no route has the path)."""
    methods: set[str] = set()
    probe = {**scope, "type": "http"}
    for route in _flat(app.router.routes):
        match, _ = route.matches(probe)
        if match == Match.NONE:
            continue
        route_methods = getattr(route, "methods", None)
        methods |= set(route_methods) if route_methods else {"GET", "HEAD"}  # a mount: static files
    return methods


def _flat(routes):
    """The routes, with those of included routers (FastAPI wraps each ``include_router`` in one
    object; our routers carry their prefix in their routes' paths)."""
    for route in routes:
        inner = getattr(route, "original_router", None)
        if inner is not None:
            yield from _flat(inner.routes)
        else:
            yield route


async def http_error(request: Request, exc: StarletteHTTPException):
    """Starlette's 405 names the methods of the first route of the path only (GET /studies has a POST
    sibling): the ``Allow`` of a 405 lists every method the path serves."""
    if exc.status_code == 405:
        allow = ", ".join(sorted(allowed_methods(request.app, request.scope)))
        exc = StarletteHTTPException(405, exc.detail, headers={**(exc.headers or {}), "Allow": allow})
    return await http_exception_handler(request, exc)


ERROR = {"type": "object", "properties": {"detail": {"type": "string"}}, "required": ["detail"], "title": "Error"}


def _document(app: FastAPI, registry: Registry, bearer: bool, reads_too: bool) -> None:
    """Make /openapi.json describe what the server answers besides each route's own responses:
    400 (a bad Content-Length), 404 (an unknown id), 413 (a body over the limit), 503 (the store
    is unavailable, with Retry-After) and, with a token, 401 and the bearer scheme (the docs
    page's "Authorize" button); and the scenarios a spec may name."""
    default = app.openapi

    def openapi():
        if app.openapi_schema:
            return app.openapi_schema
        schema = default()
        components = schema.setdefault("components", {})
        components.setdefault("schemas", {})["Error"] = ERROR
        ref = {"application/json": {"schema": {"$ref": "#/components/schemas/Error"}}}
        retry = {"Retry-After": {"description": "seconds to wait before trying again", "schema": {"type": "integer"}}}
        if bearer:
            components.setdefault("securitySchemes", {})["bearer"] = {
                "type": "http",
                "scheme": "bearer",
                "description": "GELSWEEP_API_TOKEN",
            }
        for path, ops in schema.get("paths", {}).items():
            for method, op in ops.items():
                responses = op.setdefault("responses", {})
                responses.setdefault(
                    "400", {"description": "malformed request (an invalid Content-Length)", "content": ref}
                )
                if "{" in path:
                    responses.setdefault("404", {"description": "no such resource", "content": ref})
                if "requestBody" in op:
                    responses.setdefault(
                        "413", {"description": "request body over GELSWEEP_MAX_BODY_BYTES", "content": ref}
                    )
                responses.setdefault(
                    "503",
                    {"description": "the store is unavailable: detail says why", "headers": retry, "content": ref},
                )
                if bearer and (method.upper() not in READ_METHODS or (reads_too and path != "/health")):
                    op["security"] = [{"bearer": []}]
                    responses.setdefault("401", {"description": "no or a wrong API token", "content": ref})
        spec = components["schemas"].get("StudySpec", {}).get("properties", {}).get("scenario")
        if spec is not None:  # a spec's scenario is one of this server's, as the route checks
            spec["enum"] = registry.names()
        app.openapi_schema = schema
        return schema

    app.openapi = openapi  # type: ignore[method-assign]  # FastAPI's documented way to customise the schema
