"""A fast stand-in for the engine's diagnosis: a measured-data parser, run_diagnosis and write_report.

``install(monkeypatch)`` puts this module in place of ``gelsweep.engine.diagnosis.measured`` (and
``gelsweep.engine.diagnosis.candidates``: the fake's CANDIDATES are what options may name) and patches
``gelsweep.engine.diagnosis.run_diagnosis`` / ``write_report``, so the service's own code
(api/diagnosis.py) runs unchanged on top of it. Measured CSV: ``test_id,strain,stress_kPa``;
JSON: ``{"tests": [{"id", "strain": [...], "stress_Pa": [...]}]}``.
"""

from __future__ import annotations

import csv
import io
import json
import struct
import sys
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

CSV = "test_id,strain,stress_kPa\nA,0.0,0.0\nA,0.05,1.0\nA,0.10,2.5\nB,0.0,0.0\nB,0.05,1.2\nB,0.10,2.9\n"
CALLS: list[dict] = []  # one entry per run_diagnosis call (in this process)
CANDIDATES = {"strain_stiffening": None, "adhesion": None, "viscous": None}


class MeasuredDataError(ValueError):
    def __init__(self, field: str, reason: str):
        self.field, self.reason = field, reason
        super().__init__(f"{field}: {reason}")


@dataclass
class MeasuredSet:
    source: str
    tests: dict[str, dict[str, list[float]]] = field(default_factory=dict)

    def to_json(self) -> dict:
        return {
            "source": self.source,
            "tests": [
                {"test_id": k, "strain": v["strain"], "stress_Pa": v["stress_Pa"]} for k, v in self.tests.items()
            ],
        }


def _number(text, column: str) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        raise MeasuredDataError(column, f"not a number: {text!r}") from None


def parse_measured(text: str, fmt: str, source: str = "") -> MeasuredSet:
    m = MeasuredSet(source)
    if fmt == "json":
        try:
            data = json.loads(text)
        except ValueError as e:
            raise MeasuredDataError("text", f"not JSON: {e}") from None
        for t in data.get("tests", []):
            m.tests[str(t["id"])] = {
                "strain": [_number(x, "strain") for x in t["strain"]],
                "stress_Pa": [_number(x, "stress_Pa") for x in t["stress_Pa"]],
            }
    else:
        rows = list(csv.DictReader(io.StringIO(text)))
        for col in ("test_id", "strain", "stress_kPa"):
            if not rows or col not in rows[0]:
                raise MeasuredDataError(col, "missing column (test_id, strain, stress_kPa)")
        for r in rows:
            t = m.tests.setdefault(r["test_id"], {"strain": [], "stress_Pa": []})
            t["strain"].append(_number(r["strain"], "strain"))
            t["stress_Pa"].append(1e3 * _number(r["stress_kPa"], "stress_kPa"))
    if not m.tests:
        raise MeasuredDataError("tests", "no measured curve")
    return m


def run_diagnosis(measured, options, device="cpu", progress=None) -> dict:
    CALLS.append(
        {"tests": list(measured.tests), "seeds": options.seeds, "calibrate": dict(options.calibrate), "device": device}
    )
    if progress:
        progress(0.25, "calibrating the baseline")
        progress(0.75, "trying candidates")
    if options.seed_offset == 13:  # the tests' way of making the analysis fail
        raise RuntimeError("calibration diverged (fake)")
    curves = []
    for tid, t in measured.tests.items():
        s = np.asarray(t["strain"])
        y = np.asarray(t["stress_Pa"])
        curves.append({"test_id": tid, "strain": s, "measured_Pa": y, "baseline_Pa": 0.9 * y, "extended_Pa": 0.99 * y})
    return {
        "cause": "strain_stiffening",
        "parameters": {"modulus": np.float64(2.5e4), "stiffening": 3.0},
        "baseline_error": 0.12,
        "extended_error": np.float64(0.03),
        "heldout_gain": 0.6,
        "candidates": [
            {
                "name": "strain_stiffening",
                "parameters": {"stiffening": 3.0},
                "train_error": 0.03,
                "heldout_error": 0.04,
                "heldout_gain": 0.6,
                "delta_bic": -12.5,
                "justified": True,
            },
            {
                "name": "adhesion",
                "parameters": {},
                "train_error": 0.11,
                "heldout_error": float("nan"),
                "heldout_gain": 0.01,
                "delta_bic": 3.0,
                "justified": False,
            },
        ],
        "baseline": {"parameters": {"modulus": 2.4e4}, "error": 0.12},
        "patterns": [{"name": "stiffens_late", "evidence": "residual grows with strain"}],
        "curves": curves,
    }


def tiny_png() -> bytes:
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", struct.pack(">IIBBBBB", 1, 1, 8, 0, 0, 0, 0))
        + chunk(b"IDAT", zlib.compress(b"\x00\x80"))
        + chunk(b"IEND", b"")
    )


def write_report(result: dict, out_dir) -> list[Path]:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "plots").mkdir(exist_ok=True)
    (out / "diagnosis.json").write_text(json.dumps({k: v for k, v in result.items() if k != "curves"}, default=str))
    (out / "report.md").write_text(
        f"# Diagnosis\n\nCause: **{result['cause']}** <b>raw html</b>\n\n"
        "| candidate | justified |\n|---|---|\n"
        + "".join(f"| {c['name']} | {c['justified']} |\n" for c in result["candidates"])
        + "\n![fit of every test](plots/fit.png)\n\n[the JSON](diagnosis.json)\n"
    )
    (out / "plots" / "fit.png").write_bytes(tiny_png())
    return [out / "diagnosis.json", out / "report.md", out / "plots" / "fit.png"]


def install(monkeypatch) -> None:
    import gelsweep.engine.diagnosis as dx

    monkeypatch.setitem(sys.modules, "gelsweep.engine.diagnosis.measured", sys.modules[__name__])
    monkeypatch.setitem(sys.modules, "gelsweep.engine.diagnosis.candidates", sys.modules[__name__])
    monkeypatch.setattr(dx, "run_diagnosis", run_diagnosis)
    monkeypatch.setattr(dx, "write_report", write_report)
    CALLS.clear()


def execute_in_child(job, device="cpu", progress=None):
    """The worker's runner inside the spawned engine process: the fakes in place, then the service's own code."""
    import gelsweep.engine.diagnosis as dx

    sys.modules["gelsweep.engine.diagnosis.measured"] = sys.modules["gelsweep.engine.diagnosis.candidates"] = (
        sys.modules[__name__]
    )
    dx.run_diagnosis, dx.write_report = run_diagnosis, write_report
    from gelsweep.api.diagnosis import execute

    return execute(job, device=device, progress=progress)
