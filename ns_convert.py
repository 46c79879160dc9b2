#!/usr/bin/env python3
"""Rewrite the tree's references to the packages ``engine``, ``api`` and ``db`` as ``gelsweep.engine``,
``gelsweep.api`` and ``gelsweep.db`` (issue #29, one namespace: pyproject.toml installs the folders
under those names).

Every rewrite inserts ``gelsweep.`` before a package name, and only where the dotted name is one of
this tree's modules (its file exists) or a name that the package's ``__init__.py`` defines:

- import statements (``from engine.x import``, ``import api.cli as cli``), in code, docstrings,
  doctests, Markdown code and ``python -c`` strings;
- dotted module paths in Python strings and comments and in the text files (Markdown, Dockerfiles,
  YAML): ``mock.patch("engine.solver.f")``, ``sys.modules["engine.diagnosis.measured"]``,
  ``"api.diagnosis:execute"``, ``f"engine.diagnosis.{part}"``, ``engine.snapshots.animate``;
- modules run with ``-m``: ``python -m api serve``, ``[sys.executable, "-m", "api", ...]``;
- a bare package name as a string where a module name is expected (``import_module("api")``,
  ``importorskip``, ``sys.modules[...]``) and, in tests/test_dependencies.py, every bare package
  name (they name grimp's packages and the blocked modules), parametrize ids aside.

Relative imports, the word "engine" in prose, ``sqlalchemy.engine``, ``app.state.db``, variables
(``engine.url``, ``api.wait``, ``db.parent``), paths (``tests/api``) and URLs (``/api/``) are left
alone: a name preceded by a word character, ``.``, ``-``, ``/``, ``@`` or ``$`` is not a package
reference, one that is neither a module nor defined by the package is not rewritten, and neither is
a module name called like a function (``api.diagnosis(did)``: a client's method). An ``import
engine.x`` without ``as`` in code is reported, not rewritten: ``import gelsweep.engine.x`` would bind
``gelsweep``, not ``engine``.

Idempotent: ``gelsweep.engine`` is preceded by ``.``, so a second run finds nothing. Changed Python
files are then sorted and formatted with ruff (the lines grow by nine characters). CHANGELOG.md
(history), pyproject.toml and tests/test_namespace.py (written for the namespace by hand) and
bench/results/ (recorded output) are not touched. Files are those git tracks (every file outside
build folders when there is no git).

    python ns_convert.py            # rewrite, print each file changed
    python ns_convert.py --check    # exit 1 if anything would change
    python ns_convert.py --verbose  # also print each rewrite that is not an import statement
"""

from __future__ import annotations

import argparse
import ast
import functools
import io
import re
import shutil
import subprocess
import sys
import tokenize
from pathlib import Path

ROOT = Path(__file__).resolve().parent
NAMESPACE = "gelsweep"
PACKAGES = ("engine", "api", "db")
PY_DIRS = ("engine", "api", "db", "tests", "bench", "examples", "docker", ".ci")
TEXT_FILES = re.compile(r"README\.md|docs/[^/]+\.md|examples/.+\.md|docker/[^/]+|\.ci/[^/]+")
SKIP = ("ns_convert.py", "CHANGELOG.md", "pyproject.toml", "tests/test_namespace.py")
SKIP_DIRS = ("bench/results/",)
EXACT_NAME_FILES = ("tests/test_dependencies.py",)  # bare package names there are grimp's and the blocker's

NAME = r"(?:" + "|".join(PACKAGES) + r")"
DOTTED = NAME + r"(?:\.\w+)*"
NOT_AFTER = r"(?<![\w.\-/@$])"  # a package reference never follows these (sqlalchemy.engine, tests/api, x-api)
INSERT = NAMESPACE + "."

# `from engine.x import`, `import api.cli as cli`, at a statement's start: a line's (after a doctest
# prompt), or after `;`, a quote or a backtick (python -c "...", ``import api``)
IMPORT = re.compile(
    r"(?:^|(?<=[;\"'`]))[ \t]*(?:(?:>>>|\.\.\.)[ \t]+)?(?P<kw>from|import)[ \t]+"
    rf"(?P<mod>{DOTTED})(?![\w.])(?P<post>[ \t]+import\b|[ \t]+as[ \t]+\w+)?",
    re.M,
)
DOTTED_REF = re.compile(rf"{NOT_AFTER}(?P<mod>{NAME}(?:\.\w+)+)")
DASH_M = re.compile(rf"(?<![\w-])-m[ \t]+(?P<mod>{DOTTED})(?![\w.\-/])")
DASH_M_LIST = re.compile(rf"(?P<q1>[\"'])-m(?P=q1)[ \t]*,\s*(?P<q2>[\"'])(?P<mod>{DOTTED})(?P=q2)")
BARE = re.compile(rf"[rbuRBU]?(?P<q>[\"'])(?P<mod>{NAME})(?P=q)")
# a bare package name as a string where a module name is expected
MODULE_ARG = re.compile(
    r"(?:\bimport_module|\bimportorskip|\bfind_spec|\b__import__|\brun_module)\(\s*$"
    r"|\bsys\.modules\[\s*$|\bsys\.modules,\s*$"
)


@functools.cache
def is_module(dotted: str) -> bool:
    parts = dotted.split(".")
    if parts[0] not in PACKAGES or not all(p.isidentifier() for p in parts):
        return False
    base = ROOT.joinpath(*parts)
    return base.with_suffix(".py").is_file() or (base / "__init__.py").is_file()


@functools.cache
def defined_names(module: str) -> frozenset[str]:
    """The names a module's top level binds (and its __all__): what `module.NAME` can refer to."""
    base = ROOT.joinpath(*module.split("."))
    path = base / "__init__.py" if (base / "__init__.py").is_file() else base.with_suffix(".py")
    names: set[str] = set()
    for node in ast.parse(path.read_text(encoding="utf-8")).body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            names.add(node.name)
        elif isinstance(node, ast.Import | ast.ImportFrom):
            names.update((a.asname or a.name).split(".")[0] for a in node.names)
        elif isinstance(node, ast.Assign | ast.AnnAssign | ast.AugAssign):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for t in targets:
                names.update(n.id for n in ast.walk(t) if isinstance(n, ast.Name))
            if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "__all__" for t in targets):
                if isinstance(node.value, ast.List | ast.Tuple):
                    names.update(e.value for e in node.value.elts if isinstance(e, ast.Constant))
    return frozenset(names)


def is_reference(dotted: str, following: str) -> bool:
    """Whether a dotted name (two or more parts) names one of our modules or a module's attribute."""
    parts = dotted.split(".")
    n = 0
    while n < len(parts) and is_module(".".join(parts[: n + 1])):
        n += 1
    if n == 0:
        return False
    if n == len(parts):
        return not following.startswith("(")  # a call: a variable's method (api.diagnosis(did)), not a module
    if n == 1:  # engine.run_cases, api.Client: only what the package's __init__ defines (not engine.url)
        return parts[1] in defined_names(parts[0])
    return True


class Rewriter:
    def __init__(self, rel: str, text: str):
        self.rel, self.text = rel, text
        self.at: set[int] = set()  # offsets where "gelsweep." goes
        self.notes: list[str] = []
        self.errors: list[str] = []

    def line(self, offset: int) -> int:
        return self.text.count("\n", 0, offset) + 1

    def add(self, offset: int, what: str, note: bool = True) -> None:
        if offset not in self.at and note:
            end = re.match(r"[\w.:]*", self.text[offset:]).end()
            self.notes.append(f"{self.rel}:{self.line(offset)}: {what}: {self.text[offset : offset + end]}")
        self.at.add(offset)

    def imports(self, code_spans: list[tuple[int, int]] | None) -> None:
        for m in IMPORT.finditer(self.text):
            mod, kw, post = m["mod"], m["kw"], m["post"] or ""
            if not is_module(mod) or (kw == "from" and "import" not in post):
                continue
            in_code = code_spans is not None and any(a <= m.start("mod") < b for a, b in code_spans)
            if kw == "import" and not post and in_code:
                # `import engine.x` binds `engine`; `import gelsweep.engine.x` would bind `gelsweep`
                self.errors.append(
                    f"{self.rel}:{self.line(m.start())}: `import {mod}` without `as`: convert it by hand"
                )
                continue
            self.add(m.start("mod"), "import", note=not in_code)

    def references(self, spans: list[tuple[int, int]]) -> None:
        for a, b in spans:
            chunk = self.text[a:b]
            for m in DOTTED_REF.finditer(chunk):
                if is_reference(m["mod"], chunk[m.end() :]):
                    self.add(a + m.start("mod"), "module path")
            for m in DASH_M.finditer(chunk):
                if is_module(m["mod"]):
                    self.add(a + m.start("mod"), "-m")

    def module_lists(self) -> None:
        for m in DASH_M_LIST.finditer(self.text):
            if is_module(m["mod"]):
                self.add(m.start("mod"), "-m")

    def bare_names(self, strings: list[tuple[int, int]]) -> None:
        everywhere = self.rel in EXACT_NAME_FILES
        for a, b in strings:
            m = BARE.fullmatch(self.text, a, b)
            if not m:
                continue
            before = self.text[max(0, a - 200) : a]
            if everywhere:
                if re.search(r"\bids=\[[^\]]*$", before):  # a parametrize id, not a package
                    continue
            elif not MODULE_ARG.search(before):
                continue
            self.add(m.start("mod"), "package name")

    def result(self) -> str:
        out, last = [], 0
        for offset in sorted(self.at):
            before = self.text[last:offset]
            if re.search(r"\b[Aa]n $", before):  # "an api.x" reads "a gelsweep.api.x"
                before = before[:-2] + " "
            out += [before, INSERT]
            last = offset
        return "".join(out) + self.text[last:]


def python_spans(text: str) -> tuple[list[tuple[int, int]], list[tuple[int, int]], list[tuple[int, int]]]:
    """(strings, comments, code) as offset ranges; f-strings' literal parts count as strings."""
    starts = [0]
    for line in text.splitlines(keepends=True):
        starts.append(starts[-1] + len(line))

    def offset(pos: tuple[int, int]) -> int:
        return starts[pos[0] - 1] + pos[1]

    strings, comments, other = [], [], []
    string_types = {tokenize.STRING, getattr(tokenize, "FSTRING_MIDDLE", -1), getattr(tokenize, "TSTRING_MIDDLE", -1)}
    for tok in tokenize.generate_tokens(io.StringIO(text).readline):
        span = (offset(tok.start), offset(tok.end))
        if tok.type in string_types:
            strings.append(span)
        elif tok.type == tokenize.COMMENT:
            comments.append(span)
        else:
            other.append(span)
    code, pos = [], 0
    for a, b in sorted(strings + comments):
        if a > pos:
            code.append((pos, a))
        pos = max(pos, b)
    code.append((pos, len(text)))
    return strings, comments, code


def convert(rel: str, text: str) -> Rewriter:
    r = Rewriter(rel, text)
    if rel.endswith(".py"):
        strings, comments, code = python_spans(text)
        r.imports(code)
        r.references(strings + comments)
        r.module_lists()
        r.bare_names(strings)
    else:
        r.imports(None)
        r.references([(0, len(text))])
    return r


def files() -> list[str]:
    try:
        listed = subprocess.run(
            ["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout.split("\0")
    except (OSError, subprocess.CalledProcessError):  # not a checkout: every file but the ignored folders
        listed = [
            p.relative_to(ROOT).as_posix()
            for p in ROOT.rglob("*")
            if p.is_file() and not {"__pycache__", ".git", "build", "dist"} & set(p.relative_to(ROOT).parts)
        ]
    listed = [f for f in listed if f and f not in SKIP and not f.startswith(SKIP_DIRS) and (ROOT / f).is_file()]
    py = [f for f in listed if f.endswith(".py") and f.split("/")[0] in PY_DIRS]
    text = [f for f in listed if TEXT_FILES.fullmatch(f) and not f.endswith(".py")]
    return sorted(set(py) | set(text))


def ruff(paths: list[str]) -> None:
    exe = shutil.which("ruff")
    cmd = [exe] if exe else [sys.executable, "-m", "ruff"]
    for args in (["check", "--select", "I", "--fix", "--quiet"], ["format", "--quiet"]):
        try:
            subprocess.run([*cmd, *args, *paths], cwd=ROOT, check=True)
        except (OSError, subprocess.CalledProcessError) as e:
            sys.exit(f"ruff {' '.join(args)} failed ({e}); run `ruff check --fix . && ruff format .` by hand")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="change nothing; exit 1 if anything would change")
    parser.add_argument("--verbose", action="store_true", help="print each rewrite that is not an import statement")
    parser.add_argument("--no-ruff", action="store_true", help="do not sort and format the changed Python files")
    args = parser.parse_args()
    changed, errors = [], []
    for rel in files():
        text = (ROOT / rel).read_text(encoding="utf-8")
        r = convert(rel, text)
        errors += r.errors
        if not r.at:
            continue
        changed.append(rel)
        print(f"{rel}: {len(r.at)}")
        if args.verbose:
            print("\n".join(f"  {n}" for n in r.notes))
        if not args.check:
            (ROOT / rel).write_text(r.result(), encoding="utf-8")
    for e in errors:
        print(f"error: {e}", file=sys.stderr)
    py = [f for f in changed if f.endswith(".py")]
    if py and not args.check and not args.no_ruff:
        ruff(py)
    print(f"{len(changed)} file(s) {'to change' if args.check else 'changed'}", file=sys.stderr)
    return 1 if errors or (args.check and changed) else 0


if __name__ == "__main__":
    sys.exit(main())
