"""/health: liveness, the store's state, and the in-process worker's counters.

The store is probed for reads (``select 1``) and for writes: SQLite by an update of the
migration row that is rolled back (so a read-only file or a read-only connection shows; a
writer holding the lock makes it ``busy``, which is up), PostgreSQL by
``transaction_read_only`` (a standby, or ``default_transaction_read_only``). A store that
cannot be read or written answers 503 with ``Retry-After``; the body says why.
A plain ``def``: the SQLite write probe may wait up to a second for the lock.
"""

from fastapi import APIRouter, Request

from ..outage import OUTAGES, cause_of, unavailable
from ..registry import engine_version
from ..schemas import Health, StoreState

router = APIRouter(tags=["health"])
PROBE_BUSY_MS = 1000  # how long the write probe waits for SQLite's lock before it reports "busy" [ms]


def store_state(engine) -> StoreState:
    try:
        with engine.connect() as conn:
            conn.exec_driver_sql("select 1")
            if engine.dialect.name == "postgresql":
                if conn.exec_driver_sql("show transaction_read_only").scalar() == "on":
                    return StoreState(
                        state="read-only", cause="the store is read-only (a standby, or default_transaction_read_only)"
                    )
                return StoreState(state="ok")
            if engine.dialect.name == "sqlite":
                return _sqlite_write_probe(conn)
            return StoreState(state="ok")
    except OUTAGES as e:
        cause = cause_of(e)
        return StoreState(state="read-only" if "read-only" in cause else "unavailable", cause=cause)


def _sqlite_write_probe(conn) -> StoreState:
    old = conn.exec_driver_sql("pragma busy_timeout").scalar()
    conn.exec_driver_sql(f"pragma busy_timeout={PROBE_BUSY_MS}")
    try:
        conn.exec_driver_sql("update alembic_version set version_num = version_num")
        return StoreState(state="ok")
    except OUTAGES as e:
        cause = cause_of(e)
        if "busy" in cause:
            return StoreState(state="busy", cause=cause)
        return StoreState(state="read-only" if "read-only" in cause else "unavailable", cause=cause)
    finally:
        conn.rollback()  # the probe changes nothing
        conn.exec_driver_sql(f"pragma busy_timeout={int(old)}")


@router.get(
    "/health",
    response_model=Health,
    responses={503: {"model": Health, "description": "the store is unreachable or read-only (see store.cause)"}},
)
def health(request: Request):
    worker = getattr(request.app.state, "worker", None)
    db = request.app.state.db
    store = store_state(db.engine)
    body = Health(
        status="ok" if store.state in ("ok", "busy") else "unavailable",
        engine_version=engine_version(),
        database=db.engine.url.get_backend_name(),
        store=store,
        worker=worker.stats.as_dict() if worker else None,
    )
    if body.status != "ok":
        return unavailable(store.cause or store.state, body.model_dump())
    return body
