"""Python client of the gelsweep service.

>>> from gelsweep.api.client import Client
>>> c = Client("http://127.0.0.1:8000")            # token=... or env GELSWEEP_API_TOKEN where the server needs one
>>> sid = c.submit("examples/cor_sweep.yaml")       # a path, a YAML/JSON string or a dict
>>> c.wait(sid)                                     # progress bar on stderr
>>> rows = c.results(sid)                           # one dict per case: params and metrics (porosity: the input, porosity_reached: measured)
>>> df = c.results(sid, as_frame=True)              # pandas, one row per case, units in the column names
>>> curves = c.curves(sid)                          # case id -> {"strain": [...], "stress_Pa": [...]}
>>> pts = c.curves(sid, as_frame=True)              # one row per curve point: case_id, strain [-], stress_Pa
>>> did = c.submit_diagnosis("gel.csv", {"calibrate": {"modulus": [1e3, 1e5]}})   # measured curves: CSV or JSON
>>> d = c.wait_diagnosis(did, timeout=3600)          # d["result"]["cause"], d["result"]["parameters"], ...
>>> text = c.diagnosis_curves(did)                  # CSV: test_id, strain [-], measured_Pa, baseline_Pa, extended_Pa
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

import httpx
import yaml

DEFAULT_URL = "http://127.0.0.1:8000"
FINISHED = ("done", "failed", "cancelled")
DIAGNOSIS_FINISHED = ("done", "failed")


class ServiceError(RuntimeError):
    """The service refused a request; ``detail`` is its answer (for 422: a list of {loc, msg})."""

    def __init__(self, status: int, detail: Any):
        self.status, self.detail = status, detail
        if isinstance(detail, list):
            text = "; ".join(
                f"{'.'.join(str(p) for p in d.get('loc', [])[1:]) or 'body'}: {d.get('msg')}" for d in detail
            )
        else:
            text = str(detail)
        super().__init__(f"HTTP {status}: {text}")


def load_spec(spec: str | Path | dict) -> dict:
    """A spec from a dict, a .yaml/.yml/.json file, or YAML/JSON text."""
    if isinstance(spec, dict):
        return spec
    text = str(spec)
    if isinstance(spec, Path) or (len(text) < 4096 and "\n" not in text and Path(text).is_file()):
        text = Path(spec).read_text()
    data = yaml.safe_load(text)  # JSON is YAML
    if not isinstance(data, dict):
        raise ValueError("a study spec is a mapping (scenario, base, sweep, ...)")
    return data


def load_measured(measured: str | Path, fmt: str | None = None) -> tuple[str, str, str]:
    """(text, format, source) of measured curves: a .csv/.json file (format from the extension), or their text."""
    text = str(measured)
    if isinstance(measured, Path) or (len(text) < 4096 and "\n" not in text and Path(text).is_file()):
        path = Path(measured)
        ext = path.suffix.lower().lstrip(".")
        return path.read_text(encoding="utf-8-sig"), fmt or (ext if ext in ("csv", "json") else "csv"), path.name
    if fmt is None:
        fmt = "json" if text.lstrip().startswith(("{", "[")) else "csv"
    return text, fmt, "text"


class Client:
    def __init__(self, url: str | None = None, timeout: float = 30.0, token: str | None = None):
        """``token`` (default: env GELSWEEP_API_TOKEN) is sent as ``Authorization: Bearer`` on every request."""
        self.url = (url or os.environ.get("GELSWEEP_URL") or DEFAULT_URL).rstrip("/")
        token = token or os.environ.get("GELSWEEP_API_TOKEN") or None
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self.http = httpx.Client(base_url=self.url, timeout=timeout, headers=headers)

    def close(self) -> None:
        self.http.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _get(self, path: str, **params) -> httpx.Response:
        return self._check(self.http.get(path, params={k: v for k, v in params.items() if v is not None}))

    @staticmethod
    def _check(r: httpx.Response) -> httpx.Response:
        if r.status_code >= 400:
            try:
                detail = r.json().get("detail", r.text)
            except ValueError:
                detail = r.text
            raise ServiceError(r.status_code, detail)
        return r

    def submit(self, spec: str | Path | dict) -> str:
        """Submit a study; returns its id. Raises ServiceError naming the bad field on 422."""
        return self._check(self.http.post("/studies", json=load_spec(spec))).json()["id"]

    def study(self, study_id: str) -> dict:
        return self._get(f"/studies/{study_id}").json()

    def studies(self, **filters) -> list[dict]:
        return self._get("/studies", **filters).json()["data"]

    def case(self, case_id: str) -> dict:
        return self._get(f"/cases/{case_id}").json()

    def cancel(self, study_id: str) -> dict:
        return self._check(self.http.post(f"/studies/{study_id}/cancel")).json()

    def scenarios(self) -> list[dict]:
        return self._get("/scenarios").json()

    def wait(self, study_id: str, progress: bool = True, poll_s: float = 1.0, timeout_s: float | None = None) -> dict:
        """Poll until the study is done, failed or cancelled; returns the final study record."""
        return self._poll(
            "study",
            study_id,
            self.study,
            FINISHED,
            lambda s: ", ".join(f"{n} {k}" for k, n in s["counts"].items() if n),
            progress,
            poll_s,
            timeout_s,
        )

    def _poll(self, kind: str, rid: str, fetch, finished, postfix, progress: bool, poll_s: float, timeout_s) -> dict:
        """``fetch(rid)`` every ``poll_s`` s until its status is one of ``finished``; with ``progress``
        a bar of its progress, ``postfix(record)`` beside it; TimeoutError after ``timeout_s`` s."""
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=100, unit="%", desc=rid, bar_format="{desc}: {percentage:3.0f}%|{bar}| {postfix}")
        t0 = time.monotonic()
        try:
            while True:
                rec = fetch(rid)
                if bar is not None:
                    bar.n = round(100 * rec["progress"], 1)
                    bar.set_postfix_str(postfix(rec), refresh=True)
                if rec["status"] in finished:
                    return rec
                if timeout_s is not None and time.monotonic() - t0 > timeout_s:
                    raise TimeoutError(f"{kind} {rid} not finished after {timeout_s} s (status {rec['status']})")
                time.sleep(poll_s)
        finally:
            if bar is not None:
                bar.close()

    def table(self, study_id: str, table: str | None = None) -> dict:
        """The JSON table (``columns`` with units, ``rows``): per case, or a series such as stress_strain."""
        return self._get(f"/studies/{study_id}/results", format="json", table=table).json()

    def csv(self, study_id: str, table: str | None = None) -> str:
        return self._get(f"/studies/{study_id}/results", format="csv", table=table).text

    def results(self, study_id: str, as_frame: bool = False):
        """One row per case (params and metrics); with ``as_frame=True`` a pandas DataFrame, its
        columns named with their units as in the CSV (``cor [-]``, ``modulus_Pa``; the
        ``frames`` extra).

        A measured quantity has its own name beside its input (``porosity`` and
        ``porosity_reached``, ``particles`` and ``particle_count``: docs/results.md)."""
        t = self.table(study_id)
        if as_frame:
            from .frames import table_frame

            return table_frame(t)
        return t["rows"]

    def curves(self, study_id: str, table: str = "stress_strain", as_frame: bool = False):
        """Case id → {column: [values]} for one series of every case that has it (a compression
        case that failed while loading has its curve to the failure; ``results`` gives each status).

        With ``as_frame=True`` a tidy DataFrame instead: one row per curve point, ``case_id``
        then the series' columns with their units (``strain [-]``, ``stress_Pa``)."""
        t = self.table(study_id, table)
        if as_frame:
            from .frames import table_frame

            return table_frame(t)
        out: dict[str, dict[str, list]] = {}
        cols = [c["name"] for c in t["columns"] if c["name"] != "case_id"]
        for row in t["rows"]:
            d = out.setdefault(row["case_id"], {c: [] for c in cols})
            for c in cols:
                d[c].append(row[c])
        return out

    def parquet(self, study_id: str, table: str | None = None) -> bytes:
        """The results (or a series) table as Parquet bytes (``?format=parquet``)."""
        return self._get(f"/studies/{study_id}/results", format="parquet", table=table).content

    def submit_diagnosis(
        self, measured: str | Path, options: dict | None = None, format: str | None = None, device: str | None = None
    ) -> str:
        """Submit measured curves (a .csv/.json path or the text) for a diagnosis; returns its id.

        ``options`` are DiagnosisOptions fields (``calibrate``, ``seeds``, ``candidates``, ...);
        raises ServiceError naming the bad option or measured column on 422.
        """
        text, fmt, source = load_measured(measured, format)
        body: dict[str, Any] = {
            "measured": {"format": fmt, "text": text, "source": source[:200]},
            "options": dict(options or {}),
        }
        if device:
            body["device"] = device
        return self._check(self.http.post("/diagnoses", json=body)).json()["id"]

    def diagnosis(self, diagnosis_id: str) -> dict:
        """Status, progress and options; ``result`` when done, ``error`` when failed."""
        return self._get(f"/diagnoses/{diagnosis_id}").json()

    def diagnoses(self, **filters) -> list[dict]:
        return self._get("/diagnoses", **filters).json()["data"]

    def wait_diagnosis(
        self, diagnosis_id: str, timeout: float | None = None, poll_s: float = 2.0, progress: bool = False
    ) -> dict:
        """Poll until the diagnosis is done or failed; returns its record. TimeoutError after ``timeout`` s."""
        return self._poll(
            "diagnosis",
            diagnosis_id,
            self.diagnosis,
            DIAGNOSIS_FINISHED,
            lambda d: d.get("progress_message") or d["status"],
            progress,
            poll_s,
            timeout,
        )

    def diagnosis_curves(self, diagnosis_id: str) -> str:
        """CSV of the measured, baseline and extended curves (units in the header)."""
        return self._get(f"/diagnoses/{diagnosis_id}/curves.csv").text

    def diagnosis_file(self, diagnosis_id: str, name: str = "report.md") -> bytes:
        """One file of the report (report.md, diagnosis.json, a plot) as written by the worker."""
        return self._get(f"/diagnoses/{diagnosis_id}/files/{name}").content

    def delete(self, study_id: str) -> dict:
        """Delete a study, its cases and their results: ``{id, deleted_cases}``."""
        return self._check(self.http.delete(f"/studies/{study_id}")).json()

    def rerun(self, study_id: str) -> dict:
        """Queue a study's failed cases again: ``{id, status, requeued}``."""
        return self._check(self.http.post(f"/studies/{study_id}/rerun")).json()

    def snapshots(self, case_id: str, path: str | Path) -> Path:
        """Download a case's VTK snapshots (a zip of particles.pvd and its .vtu files) to ``path``; returns it.

        The study must have asked for them (spec ``snapshots: N``); otherwise, or while the case
        runs, ServiceError 404 with the reason. Written under a temporary name, renamed when complete.
        """
        path = Path(path)
        part = path.with_name(path.name + ".part")
        with self.http.stream("GET", f"/cases/{case_id}/snapshots.zip") as r:
            if r.status_code >= 400:
                r.read()
                self._check(r)
            with part.open("wb") as f:
                for chunk in r.iter_bytes():
                    f.write(chunk)
        part.replace(path)
        return path


def dump_json(obj, path: str | Path) -> None:
    Path(path).write_text(json.dumps(obj, indent=1))
