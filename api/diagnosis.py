"""The service's side of ``gelsweep.engine.diagnosis``: check an upload, run one diagnosis, collect its report.

Engine imports happen at call time, so the service imports and serves its other routes while
parts of ``gelsweep.engine.diagnosis`` are still missing (submissions then get a 503 saying which).

:func:`execute` is what a worker runs, in the engine child process (``settings.engine_process``)
or in its own thread: it parses the stored upload again with the engine's parser (the exact
objects the submission was checked with), runs ``run_diagnosis``, then ``write_report`` into a
temporary folder and returns the files' bytes, which the worker stores with the result. The
report is written once, where the result is made (the API process renders no plots for it).
"""

from __future__ import annotations

import logging
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from gelsweep.engine.jsonsafe import plain

log = logging.getLogger("gelsweep.diagnosis")

MEDIA_TYPES = {
    ".md": "text/markdown; charset=utf-8",
    ".png": "image/png",
    ".svg": "image/svg+xml",
    ".json": "application/json",
    ".csv": "text/csv; charset=utf-8",
    ".txt": "text/plain; charset=utf-8",
    ".pdf": "application/pdf",
}
MAX_FILE_BYTES = 20_000_000  # one report file; larger ones are left out (named in report_error)
ENGINE_PARTS = ("measured", "candidates", "analysis", "report")


class EngineMissing(RuntimeError):
    """A part of gelsweep.engine.diagnosis that this call needs is not installed here."""


class UploadError(ValueError):
    """A rejected submission: ``loc`` is the path in the request body, ``msg`` the reason."""

    def __init__(self, loc: list, msg: str, ctx: dict | None = None):
        self.loc, self.msg, self.ctx = list(loc), msg, dict(ctx or {})
        super().__init__(f"{'.'.join(map(str, loc))}: {msg}")


def engine_missing() -> str | None:
    """Which modules of gelsweep.engine.diagnosis are not installed (None: all of them are)."""
    import importlib.util

    gone = []
    for part in ENGINE_PARTS:
        name = f"gelsweep.engine.diagnosis.{part}"
        if name in sys.modules:
            continue
        try:
            found = importlib.util.find_spec(name) is not None
        except (ImportError, ValueError):
            found = False
        if not found:
            gone.append(name)
    return ", ".join(gone) or None


def _missing(exc: ImportError) -> EngineMissing:
    return EngineMissing(f"the diagnosis engine is not installed on this server ({exc})")


def parse_upload(fmt: str, text: str, source: str = "upload"):
    """The engine's MeasuredSet from an upload; UploadError naming the bad field, or EngineMissing."""
    try:
        from gelsweep.engine.diagnosis.measured import MeasuredDataError, parse_measured
    except ImportError as exc:
        raise _missing(exc) from None
    try:
        return parse_measured(text, fmt, source)
    except MeasuredDataError as exc:
        field = getattr(exc, "field", None)
        ctx = {k: getattr(exc, k) for k in ("test_id", "row") if getattr(exc, k, None) is not None}
        where = [f"test {ctx['test_id']!r}"] if "test_id" in ctx else []
        where += [f"{getattr(exc, 'row_label', 'row')} {ctx['row']}"] if "row" in ctx else []
        msg = ": ".join([*where, str(getattr(exc, "reason", exc))])
        raise UploadError(["measured", *([field] if field else ["text"])], msg, ctx) from None
    except (ValueError, TypeError, KeyError, IndexError, AttributeError) as exc:  # the parser's own slip on odd input
        raise UploadError(["measured", "text"], f"cannot read the {fmt} data: {type(exc).__name__}: {exc}") from None


def parse_options(options: dict[str, Any] | None):
    """Checked DiagnosisOptions; UploadError naming the option (ParamError.field), or EngineMissing."""
    from gelsweep.engine.params import ParamError

    fixed = options.get("fixed") if isinstance(options, dict) else None
    if isinstance(fixed, dict) and fixed.get("packing"):  # the engine would read it as a path on the server
        raise UploadError(
            ["options", "fixed", "packing"], "a diagnosis makes its own packings; the server reads no packing path"
        )
    try:
        from gelsweep.engine.diagnosis import DiagnosisOptions

        return DiagnosisOptions.from_json({} if options is None else options)
    except ParamError as exc:
        raise UploadError(["options", exc.field], exc.reason) from None
    except ImportError as exc:  # check() imports the candidates table
        raise _missing(exc) from None
    except (TypeError, ValueError) as exc:
        raise UploadError(["options"], f"{type(exc).__name__}: {exc}") from None


def measured_json(measured) -> dict:
    """The MeasuredSet as stored: JSON-safe SI (``MeasuredSet.to_json()``)."""
    out = plain(measured.to_json())
    return out if isinstance(out, dict) else {"data": out}


def execute(job: dict, device: str = "cpu", progress: Callable[[float, str], None] | None = None):
    """Run one stored diagnosis: ``(result, files, report_error)``.

    ``job`` holds ``format``, ``text``, ``source`` (the upload) and ``options`` (stored JSON);
    ``files`` is a list of ``(name, media_type, bytes)`` written by ``write_report``.
    """
    import gelsweep.engine.diagnosis as dx

    measured = parse_upload(job["format"], job["text"], job.get("source") or "upload")
    options = parse_options(job.get("options") or {})
    raw = dx.run_diagnosis(measured, options, device=device, progress=progress)
    if not isinstance(raw, dict):
        raise TypeError(f"run_diagnosis returned {type(raw).__name__}, not a dict")
    result = plain(raw)
    files, report_error = write_report_files(raw)
    return result, files, report_error


def write_report_files(result: dict) -> tuple[list[tuple[str, str, bytes]], str | None]:
    """``write_report`` into a temporary folder; the files' (name, media type, bytes) and why any are missing."""
    try:
        import gelsweep.engine.diagnosis as dx

        from .plots import _lock  # matplotlib is not thread-safe: a worker thread beside the pages' plots

        with tempfile.TemporaryDirectory(prefix="gelsweep-report-") as tmp, _lock:
            out = Path(tmp)
            written = dx.write_report(result, out) or []
            paths = [Path(p) for p in written] or sorted(p for p in out.rglob("*") if p.is_file())
            files, skipped = [], []
            for p in dict.fromkeys(paths):
                p = p if p.is_absolute() else out / p
                if not p.is_file():
                    continue
                try:
                    name = p.resolve().relative_to(out.resolve()).as_posix()
                except ValueError:
                    name = p.name  # written outside the folder it was given
                size = p.stat().st_size
                if size > MAX_FILE_BYTES or len(name) > 200:
                    skipped.append(name)
                    continue
                files.append((name, MEDIA_TYPES.get(p.suffix.lower(), "application/octet-stream"), p.read_bytes()))
    except Exception as exc:  # the result stands without its report
        log.exception("write_report failed")
        return [], f"write_report failed: {type(exc).__name__}: {exc}"
    note = f"left out (over {MAX_FILE_BYTES} bytes or a long name): {', '.join(skipped)}" if skipped else None
    return files, note


def resolve(runner: str) -> Callable:
    """``"module:function"`` → the function (the worker's runner; tests name a fake)."""
    import importlib

    module, _, name = runner.partition(":")
    return getattr(importlib.import_module(module), name or "execute")
