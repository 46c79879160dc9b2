"""FastAPI dependencies: settings, one session per request, the scenario registry.

They are ``async`` on purpose: they do no I/O (a Session connects lazily, in the route's
thread), and an async dependency runs on the event loop instead of taking a threadpool hop.
"""

from __future__ import annotations

from collections.abc import AsyncIterator
from typing import Annotated

from fastapi import Depends, Request
from sqlalchemy.orm import Session

from .registry import Registry
from .settings import Settings


async def get_settings(request: Request) -> Settings:
    return request.app.state.settings


async def get_session(request: Request) -> AsyncIterator[Session]:
    session = request.app.state.db.sessions()
    try:
        yield session
    finally:
        session.close()  # the route's thread is done with it; returns the connection to the pool


async def get_registry(request: Request) -> Registry:
    return request.app.state.registry


SettingsDep = Annotated[Settings, Depends(get_settings)]
SessionDep = Annotated[Session, Depends(get_session)]
RegistryDep = Annotated[Registry, Depends(get_registry)]
