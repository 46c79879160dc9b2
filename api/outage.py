"""Store outages: a 503 with the cause and ``Retry-After`` instead of a bare 500.

Any route whose store is unreachable, read-only, full or busy past its timeout answers
``503 {"detail": "store unavailable: <cause>"}``. The cause is a short classification of
the driver's error, never its text (a PostgreSQL error names the server's socket path or host).
"""

from __future__ import annotations

import logging

from fastapi import Request
from fastapi.responses import JSONResponse
from sqlalchemy import exc as sa_exc

log = logging.getLogger("gelsweep.api")

RETRY_AFTER_S = 5
"""``Retry-After`` of a 503 [s]: long enough for a restart of the store or a freed disk to show."""

OUTAGES = (sa_exc.OperationalError, sa_exc.InterfaceError, sa_exc.DisconnectionError, sa_exc.TimeoutError)
"""SQLAlchemy errors that mean the store, not the request, is at fault (a pool timeout included)."""

_CAUSES = (
    (("readonly", "read-only", "read only"), "the store is read-only"),
    (
        ("disk is full", "no space left", "disk full", "database or disk is full", "could not extend file"),
        "the store's disk is full",
    ),
    (("disk i/o error", "i/o error"), "the store's disk failed (I/O error)"),
    (("database is locked", "lock timeout", "deadlock"), "the store is busy (locked past its timeout)"),
    (("queuepool limit", "timed out"), "the store did not answer in time"),
    (
        (
            "connect",
            "connection",
            "server closed",
            "terminating",
            "starting up",
            "shutting down",
            "no such file",
            "unable to open database",
        ),
        "the store cannot be reached",
    ),
)


def cause_of(error: BaseException) -> str:
    """A short cause of a store error, from its message (which is not passed on)."""
    text = f"{error} {getattr(error, 'orig', '')}".lower()
    for needles, cause in _CAUSES:
        if any(n in text for n in needles):
            return cause
    return f"the store failed ({type(getattr(error, 'orig', None) or error).__name__})"


def unavailable(cause: str, body: dict | None = None) -> JSONResponse:
    return JSONResponse(
        status_code=503,
        content=body or {"detail": f"store unavailable: {cause}"},
        headers={"Retry-After": str(RETRY_AFTER_S)},
    )


async def store_outage(request: Request, error: Exception) -> JSONResponse:
    cause = cause_of(error)
    log.error("%s %s: store unavailable: %s (%s)", request.method, request.url.path, cause, error)
    return unavailable(cause)
