"""One namespace (issue #29): the folders engine/, api/ and db/ install as gelsweep.engine,
gelsweep.api and gelsweep.db, and nothing else installs at the top level, so a distribution named
like one of the folders (the index has a `db`) can neither overwrite them nor be shadowed by them.

The wheel is built once, from a copy of what pyproject.toml packages (not the checkout's build/);
imports run in a fresh interpreter from a temporary folder with the safe path (-P), so the
checkout's root is not on sys.path.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import tomllib
import zipfile
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
PACKAGE_DIR: dict[str, str] = PYPROJECT["tool"]["setuptools"]["package-dir"]  # gelsweep.engine -> engine
FOLDERS = sorted(PACKAGE_DIR.values())
SHIPPED = {".py", ".html", ".css", ".js", ".mako"}  # what the folders hold that the wheel must carry
VERSION = PYPROJECT["project"]["version"]


def _can_build_here() -> bool:
    """Whether this environment has the build requirements (no download needed)."""
    try:
        import setuptools
    except ImportError:
        return False
    major, minor = (int(x) for x in setuptools.__version__.split(".")[:2])
    return (major, minor) >= (70, 1) or ((major, minor) >= (68, 0) and importlib.util.find_spec("wheel") is not None)


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Iterator[zipfile.ZipFile]:
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    src.mkdir()
    for name in ("pyproject.toml", PYPROJECT["project"]["readme"]):
        shutil.copy(ROOT / name, src / name)
    for folder in FOLDERS:
        shutil.copytree(ROOT / folder, src / folder, ignore=shutil.ignore_patterns("__pycache__"))
    cmd = [sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", str(src), "-w", str(tmp / "dist")]
    if _can_build_here():
        cmd.insert(4, "--no-build-isolation")
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    (path,) = (tmp / "dist").glob("gelsweep-*.whl")
    with zipfile.ZipFile(path) as z:
        yield z


def test_the_wheel_holds_the_namespace_only(wheel):
    tops = {name.split("/")[0] for name in wheel.namelist()}
    assert tops == {"gelsweep", f"gelsweep-{VERSION}.dist-info"}
    assert "gelsweep/__init__.py" not in wheel.namelist()  # an implicit namespace package
    assert wheel.read(f"gelsweep-{VERSION}.dist-info/top_level.txt").decode().split() == ["gelsweep"]


def test_the_wheel_holds_every_module_and_data_file(wheel):
    # a subpackage missing from [tool.setuptools] packages would be left out silently
    expected = {
        f"{package.replace('.', '/')}/{path.relative_to(ROOT / folder).as_posix()}"
        for package, folder in PACKAGE_DIR.items()
        for path in (ROOT / folder).rglob("*")
        if path.suffix in SHIPPED and "__pycache__" not in path.parts
    }
    assert len(expected) > 50
    assert expected - set(wheel.namelist()) == set()


def test_the_command_is_the_namespaced_console(wheel):
    entry_points = wheel.read(f"gelsweep-{VERSION}.dist-info/entry_points.txt").decode()
    assert "gelsweep = gelsweep.api.console:main" in entry_points.splitlines()


# what a fresh interpreter resolves: the three packages' files and, for each folder's bare name,
# the file that a top-level import of it would load (None: none)
RESOLVE = """
import importlib.util, json, sys
import gelsweep.engine, gelsweep.api, gelsweep.db
out = {m.__name__: m.__file__ for m in (gelsweep.engine, gelsweep.api, gelsweep.db)}
for name in sys.argv[1:]:
    spec = importlib.util.find_spec(name)
    out[name] = spec and (spec.origin or list(spec.submodule_search_locations or []))
print(json.dumps(out))
"""


def _resolve(cwd: Path, path: Path | None = None) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONSAFEPATH"] = "1"
    if path is not None:
        env["PYTHONPATH"] = str(path)
    r = subprocess.run(
        [sys.executable, "-P", "-c", RESOLVE, *FOLDERS], capture_output=True, text=True, cwd=cwd, env=env, timeout=120
    )
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def _inside(found, folder: Path) -> bool:
    paths = found if isinstance(found, list) else [found]
    return any(Path(p).resolve().is_relative_to(folder.resolve()) for p in paths if p)


def test_the_wheel_imports_as_gelsweep_only(wheel, tmp_path):
    site = tmp_path / "site"
    wheel.extractall(site)
    found = _resolve(tmp_path, site)
    for package in PACKAGE_DIR:
        assert _inside(found[package], site / package.replace(".", "/")), found
    for folder in FOLDERS:
        assert not _inside(found[folder], site) and not _inside(found[folder], ROOT), found


def test_the_install_imports_as_gelsweep_only(tmp_path):
    found = _resolve(tmp_path)
    for folder in FOLDERS:  # a top-level engine, api or db is not ours (None, or another distribution's)
        assert not _inside(found[folder], ROOT), found
    direct_url = importlib.metadata.distribution("gelsweep").read_text("direct_url.json")
    info = json.loads(direct_url or "{}")
    if info.get("dir_info", {}).get("editable") and _inside(info["url"].removeprefix("file://"), ROOT):
        for package, folder in PACKAGE_DIR.items():  # this checkout's files, through the editable install
            assert _inside(found[package], ROOT / folder), found
