"""gelsweep service: FastAPI app, worker, pages, client and CLI commands.

Heavy imports are lazy: ``import gelsweep.api`` does not import FastAPI, SQLAlchemy or Warp.
"""

__all__ = ["create_app", "Client"]


def __getattr__(name):
    if name == "create_app":
        from .main import create_app

        return create_app
    if name == "Client":
        from .client import Client

        return Client
    raise AttributeError(name)
