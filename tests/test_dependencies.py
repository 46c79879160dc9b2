"""Dependencies point one way (api → engine, api → db), the import graph has no cycle, the
declared dependencies are what the code imports, and the engine runs without the service's.

The import graph is grimp's (the library behind import-linter): it resolves relative imports,
``from . import name`` to a submodule or an attribute, and imports inside functions (the
lazy ones count: they are dependencies too), which a hand-written AST walk would each have to
get right. Cycles are found with the standard library's graphlib on grimp's edges.
"""

from __future__ import annotations

import graphlib
import importlib.metadata
import json
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import grimp  # the test extra's: a missing one fails here rather than skipping the checks
import pytest

ROOT = Path(__file__).resolve().parents[1]
OURS = ("gelsweep.engine", "gelsweep.api", "gelsweep.db")
ALLOWED_CYCLES: list[set[str]] = []  # none: a cycle is a module pair that cannot be changed alone


@pytest.fixture(scope="module")
def graph():
    # the installed packages (pip install -e . of this checkout); grimp takes a namespace's portions
    return grimp.build_graph(*OURS, include_external_packages=True, cache_dir=None)


def _ours(module: str) -> bool:
    return any(module == p or module.startswith(p + ".") for p in OURS)


@pytest.mark.parametrize(
    ("importer", "imported"),
    [
        ("gelsweep.engine", "gelsweep.api"),
        ("gelsweep.engine", "gelsweep.db"),
        ("gelsweep.db", "gelsweep.api"),
        ("gelsweep.db", "gelsweep.engine"),
    ],
)
def test_dependencies_point_one_way(graph, importer, imported):
    chains = graph.find_shortest_chains(importer=importer, imported=imported, as_packages=True)
    assert not chains, f"{importer} must not import {imported}: " + "; ".join(" -> ".join(c) for c in chains)


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Every cycle, one at a time: graphlib reports one; an edge of it is removed and the sort retried."""
    found = []
    edges = {k: set(v) for k, v in edges.items()}
    while True:
        try:
            graphlib.TopologicalSorter(edges).prepare()
            return found
        except graphlib.CycleError as e:
            cycle = e.args[1]  # each node is a predecessor (an import) of the next
            found.append(cycle)
            edges[cycle[1]].discard(cycle[0])


def test_no_import_cycles(graph):
    edges = {m: {d for d in graph.find_modules_directly_imported_by(m) if _ours(d)} for m in graph.modules if _ours(m)}
    cycles = _cycles(edges)
    unexpected = [c for c in cycles if set(c) not in ALLOWED_CYCLES]
    assert not unexpected, "import cycles: " + "; ".join(" -> ".join(c) for c in unexpected)


def test_the_cycle_finder_finds_a_cycle():
    # the check above must be able to fail: a three-module ring and a pair, in a graph with a tail
    edges = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a", "e"}, "e": {"d"}, "f": {"d"}}
    assert sorted(sorted(set(c)) for c in _cycles(edges)) == [["a", "b", "c"], ["d", "e"]]


def _name(requirement: str) -> str:
    return re.match(r"[A-Za-z0-9._-]+", requirement).group(0).lower().replace("_", "-")


def _declared() -> tuple[set[str], dict[str, set[str]]]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    extras = {
        k: {_name(r) for r in v if not r.startswith("gelsweep")} for k, v in project["optional-dependencies"].items()
    }
    return {_name(r) for r in project["dependencies"]}, extras


def _distributions(graph, package: str) -> set[str]:
    """The distributions that ``package``'s modules import (the installed ones that provide them)."""
    provides = importlib.metadata.packages_distributions()
    imported = {
        d for m in graph.find_descendants(package) | {package} for d in graph.find_modules_directly_imported_by(m)
    }
    tops = {d.split(".")[0] for d in imported if not _ours(d)} - set(sys.stdlib_module_names)
    missing = tops - set(provides)
    assert not missing, f"{package} imports {missing}, which no installed distribution provides"
    return {_name(dist) for top in tops for dist in provides[top]}


def test_the_engine_install_is_what_the_engine_imports(graph):
    core, extras = _declared()
    engine = _distributions(graph, "gelsweep.engine")
    # meshio: `run --snapshots` checks for it and names the vtk extra (tests/engine/test_snapshots.py)
    assert engine - core == extras["vtk"], "the engine imports what its install does not bring"
    assert core - engine == set(), "the engine's install brings what the engine does not import"


def test_the_service_extra_is_what_the_service_adds(graph):
    from gelsweep.api.console import SERVICE_MODULES

    core, extras = _declared()
    service = _distributions(graph, "gelsweep.api") | _distributions(graph, "gelsweep.db")
    optional = extras["frames"]  # client.results(as_frame=True), ?format=parquet: imported where used
    # needed without an import statement: jinja2 by starlette's Jinja2Templates (the pages),
    # plotly for the plotly.min.js it bundles (served to the pages, found by gelsweep.api.main.plotly_assets)
    unimported = {"jinja2", "plotly"}
    assert (service - core - optional) | unimported == extras["service"]
    assert {_name(d) for d in SERVICE_MODULES.values()} == extras["service"]


def test_service_commands_listed_without_the_service_are_the_registered_ones():
    import click

    from gelsweep.api.cli import register
    from gelsweep.api.console import SERVICE_COMMANDS

    group = click.Group()
    register(group)
    assert sorted(group.commands) == sorted(SERVICE_COMMANDS)


# Blocks packages by name (env GELSWEEP_BLOCK, comma-separated: a package and its submodules) before
# anything is imported, as if they were not installed, then runs the module argv[1] as `python -m` would.
BLOCKER = """
import os, runpy, sys
class Block:
    names = os.environ["GELSWEEP_BLOCK"].split(",")
    def find_spec(self, name, path=None, target=None):
        if any(name == n or name.startswith(n + ".") for n in self.names):
            raise ModuleNotFoundError(f"No module named {name!r} (blocked)", name=name)
        return None
sys.meta_path.insert(0, Block())
module = sys.argv[1]
sys.argv = [module, *sys.argv[2:]]
runpy.run_module(module, run_name="__main__", alter_sys=True)
"""
# the service extra, the optional extras, and what the service's packages bring with them
SERVICE_ONLY = [
    "fastapi",
    "fastapi_offline",
    "starlette",
    "uvicorn",
    "h11",
    "pydantic_settings",
    "sqlalchemy",
    "alembic",
    "httpx",
    "jinja2",
    "markdown_it",
    "plotly",
    "psycopg",
    "pandas",
    "pyarrow",
    "meshio",
]


def _blocked(module: str, *args: str, block: list[str], cwd: Path):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "GELSWEEP_BLOCK": ",".join(block)}
    return subprocess.run(
        [sys.executable, "-c", BLOCKER, module, *args], capture_output=True, text=True, timeout=300, cwd=cwd, env=env
    )


def test_the_engine_runs_without_the_service(tmp_path):
    # the engine's own command line, with the service's dependencies and the service's own
    # packages absent: a two-disc collision runs to its summary
    out = tmp_path / "out"
    r = _blocked(
        "gelsweep.engine.cli",
        "run",
        "collision",
        "--quiet",
        "--out",
        str(out),
        block=[*SERVICE_ONLY, "gelsweep.api", "gelsweep.db"],
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr
    (case,) = json.loads((out / "summary.json").read_text())["cases"]
    assert case["status"] == "done" and 0.4 < case["metrics"]["measured_cor"] < 0.6, case
    # a service command is not silently missing: the engine says where it is
    r = _blocked("gelsweep.engine.cli", "serve", block=[*SERVICE_ONLY, "gelsweep.api", "gelsweep.db"], cwd=tmp_path)
    assert r.returncode == 2 and "gelsweep[service]" in r.stderr, r.stderr


def _one_line(text: str) -> str:
    lines = [line for line in text.strip().splitlines() if line.strip()]
    assert len(lines) == 1, text
    return lines[0]


@pytest.mark.parametrize("block", [SERVICE_ONLY, ["fastapi"], ["sqlalchemy", "alembic"]], ids=["all", "fastapi", "db"])
def test_gelsweep_without_the_service_keeps_the_engine_and_names_what_is_missing(tmp_path, block):
    r = _blocked("gelsweep.api.console", "--help", block=block, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    listed = set(re.findall(r"^  ([a-z-]+) ", r.stdout, re.M))
    assert {"run", "params", "diagnose", "serve", "submit", "worker", "backup"} <= listed, r.stdout
    assert "not installed" in r.stdout
    missing = [m for m in block if m in ("fastapi", "sqlalchemy", "alembic", "httpx")]
    for command in ("serve", "submit", "status", "worker"):
        r = _blocked("gelsweep.api.console", command, "--url", "http://127.0.0.1:9", "s0001", block=block, cwd=tmp_path)
        line = _one_line(r.stderr)
        assert r.returncode == 1 and f"gelsweep {command} is a service command" in line, r.stderr
        assert all(m in line for m in missing) and "pip install 'gelsweep[service]'" in line, line
    # the engine's commands are unaffected
    r = _blocked("gelsweep.api.console", "params", "collision", "--json", block=block, cwd=tmp_path)
    assert r.returncode == 0 and json.loads(r.stdout)["name"] == "collision", r.stderr
