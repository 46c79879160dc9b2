"""The ``gelsweep`` command: the engine's commands (``gelsweep.engine.cli``) and the service's (``gelsweep.api.cli``).

The command line is assembled here, where both packages are visible, so that the engine never
imports the service. The engine's commands need only the engine's dependencies. The service's
are listed whether or not its dependencies are installed: where one is missing, they stop with
one line that names it and the install that brings it, never a silent drop from ``--help``.
"""

from __future__ import annotations

import importlib.util
import sys

import click

from gelsweep.engine.cli import main as engine_main

__all__ = ["main", "SERVICE_COMMANDS", "SERVICE_MODULES", "missing_service_modules"]

# what api/ and db/ import beyond the engine's dependencies: import name -> distribution of the
# `service` extra (pyproject.toml; tests/test_dependencies.py checks that the two agree)
SERVICE_MODULES = {
    "fastapi": "fastapi",
    "fastapi_offline": "fastapi-offline",
    "starlette": "starlette",
    "uvicorn": "uvicorn",
    "h11": "h11",
    "pydantic_settings": "pydantic-settings",
    "sqlalchemy": "sqlalchemy",
    "alembic": "alembic",
    "httpx": "httpx",
    "jinja2": "jinja2",
    "markdown_it": "markdown-it-py",
    "plotly": "plotly",
}
# the names gelsweep.api.cli.register adds (tests/test_dependencies.py checks them against it), known
# here without importing gelsweep.api.cli, which needs the service's dependencies
SERVICE_COMMANDS = (
    "serve",
    "worker",
    "wait-for-db",
    "submit",
    "status",
    "results",
    "cancel",
    "rerun",
    "delete",
    "submit-diagnosis",
    "diagnosis-status",
    "backup",
)
INSTALL_HINT = "pip install 'gelsweep[service]'"


def _found(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):  # a finder that refuses it, or a module without a spec
        return False


def missing_service_modules() -> list[str]:
    """The distributions of the service's dependencies that are not installed (none: [])."""
    return [dist for module, dist in SERVICE_MODULES.items() if not _found(module)]


def _unavailable(name: str, missing: list[str]) -> click.Command:
    """A stand-in for service command NAME: any arguments, one line naming what is missing, exit 1."""
    why = f"gelsweep {name} is a service command; it needs {', '.join(missing)} (not installed): {INSTALL_HINT}"

    @click.command(
        name,
        help=f"(not installed: needs {', '.join(missing)}; {INSTALL_HINT})",
        context_settings={"ignore_unknown_options": True, "allow_extra_args": True, "help_option_names": []},
        add_help_option=False,
    )
    def command() -> None:
        click.echo(f"error: {why}", err=True)
        sys.exit(1)

    return command


@click.group()
@click.version_option(package_name="gelsweep")
def main() -> None:
    """gelsweep: batched 2D DEM of hydrogel bioinks, and a sweep service."""


for _cmd in engine_main.commands.values():
    main.add_command(_cmd)

_missing = missing_service_modules()
if _missing:
    for _name in SERVICE_COMMANDS:
        main.add_command(_unavailable(_name, _missing))
else:
    from .cli import register

    register(main)

if __name__ == "__main__":  # pragma: no cover
    main(prog_name="gelsweep")
