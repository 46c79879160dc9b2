"""Measured uniaxial-compression curves with units in the header → SI (:class:`MeasuredSet`).

A researcher's stress-strain curves come as CSV or JSON with their own units; everything
is converted to SI here, so the rest of :mod:`gelsweep.engine.diagnosis` only sees
strain [-] (a fraction, never %), stress [Pa] (compressive positive) and per-test
conditions keyed by the scenario parameter they set (``platen_speed`` [m/s],
``strain_rate`` [1/s], ``radius``/``width``/``height``/``thickness`` [m], ...).

CSV
---
One row per point; several tests may share one file. Blank lines are skipped anywhere,
lines starting with ``#`` only above the header (a preamble). The delimiter is ``,``
(``;`` or a tab if the header line has no comma). Row numbers in messages are the
file's line numbers (the header's line included).

Each header cell names a column and its unit, as ``name [unit]`` (or ``name (unit)``)
or as a ``name_unit`` suffix: ``stress [kPa]``, ``stress_Pa``, ``strain [%]``,
``platen_speed_mm_per_s``, ``strain_rate_per_s``, ``temperature_C``. Names are
case-insensitive; spaces and hyphens count as ``_``.

=====================  ========  ===============================================  =====================
column                 needed    units accepted (case-insensitive; µ = u)          without a unit
=====================  ========  ===============================================  =====================
``strain``             yes       ``-``, ``1``, ``mm/mm``, ``m/m``, ``%``           fraction
``stress``             yes       Pa, kPa, MPa, GPa, N/m^2, kN/m^2, N/mm^2          error
``test_id``/``test``   no        (none)                                            all rows: test ``"1"``
``path``               no        values loading | unloading (also load | unload)   all ``loading``
``time``               no        s, ms, min, h; checked, then ignored              s
``platen_speed``       no        m/s, cm/s, mm/s, mm/min, um/s, m/min              error
``strain_rate``        no        1/s, s^-1, /s, %/s, 1/min, min^-1, %/min          error
``radius``, ``width``,
``height``,
``thickness``          no        m, cm, mm, um                                     error
``temperature_C``      no        degC, C, °C, K                                    °C (name says so)
``relative_humidity``,
``porosity``           no        ``-``, ``1``, ``%``                               fraction
``seating_stress``
(``normal_stress``)    no        as ``stress``                                     error
=====================  ========  ===============================================  =====================

``seating_stress`` is the platen stress at which a test's strain counts from; for a shear
test (``loading=shear``) it is the normal stress the specimen is sheared under, hence the
``normal_stress`` spelling.

Suffix spellings: ``_per_`` stands for ``/`` (``m_per_s``, ``mm_per_min``), a leading
``per_`` for ``1/`` (``per_s``), ``percent``/``pct`` for ``%``.

Condition columns (every row from ``platen_speed`` down) are per test: a value must be the
same on every row of a test (a blank cell means "same as the test's other rows"; a test
with only blanks lacks that condition). Columns with other names are ignored; a known
name with an unknown unit is an error.

JSON
----
Either ``{"units": {...}, "tests": [...]}`` or a bare list of tests. A test is ::

    {"id": "A",                                   # optional, default its 1-based position
     "units": {"strain": "%", "stress": "kPa", "platen_speed": "mm/s"},
     "strain": [0, 1, 2, ...], "stress": [0, 0.8, 1.7, ...],
     "path": ["loading", ..., "unloading"],      # optional, default all loading
     "conditions": {"platen_speed": 0.1}}         # optional; units from "units"

A top-level ``"units"`` applies to every test; a test's own ``"units"`` overrides it key by
key. Unit keys and units are those of the CSV table. Unknown condition keys are an error
(a JSON ``conditions`` object has no other purpose, so an unknown key is a typo).

Validation (both formats)
-------------------------
Every problem raises :class:`MeasuredDataError` naming the column or key, the reason and,
where known, the file, test and row: missing strain/stress, an unknown unit (the accepted
ones are listed), a stress without a unit, a non-numeric, NaN or infinite value, a
negative strain, fewer than 3 loading points in a test, a loading strain that does not
strictly increase (over the test's loading points, in file order), an unloading strain
that increases over the point before it, no positive stress on loading (sign convention),
a condition that changes within a test, duplicate columns, an empty file. A cyclic test
(load, unload, reload) is thus rejected; give each cycle its own test id.

Points keep file order within a test; tests keep the order of their first appearance.
"""

from __future__ import annotations

import csv
import json
import math
import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "LOADING",
    "UNLOADING",
    "CONDITION_UNITS",
    "MeasuredDataError",
    "MeasuredTest",
    "MeasuredSet",
    "load_measured",
    "parse_measured",
    "write_measured_csv",
]

LOADING = "loading"
UNLOADING = "unloading"
_PATH_VALUES = {"loading": LOADING, "load": LOADING, "unloading": UNLOADING, "unload": UNLOADING}


class MeasuredDataError(ValueError):
    """Measured data were rejected.

    ``field`` is the column or key at fault (``"file"`` for the file as a whole),
    ``reason`` says why. ``str()`` is ``f"{field}: {reason}"``, prefixed, where known, with
    the file name (``source``), the test id (``test_id``) and the row (``row``; for JSON
    the 1-based point index, shown as ``point N``)::

        data.csv: test 'A': row 7: stress: not a number ('abc')
    """

    def __init__(
        self,
        field: str,
        reason: str,
        *,
        source: str = "",
        test_id: str | None = None,
        row: int | None = None,
        row_label: str = "row",
    ):
        self.field = field
        self.reason = reason
        self.source = source
        self.test_id = test_id
        self.row = row
        self.row_label = row_label
        super().__init__(field, reason)

    def __str__(self) -> str:
        parts = []
        if self.source:
            parts.append(self.source)
        if self.test_id is not None:
            parts.append(f"test {self.test_id!r}")
        if self.row is not None:
            parts.append(f"{self.row_label} {self.row}")
        parts += [self.field, self.reason]
        return ": ".join(parts)

    def __reduce__(self):  # keep the context when pickled (e.g. across processes)
        return (self.__class__, (self.field, self.reason), dict(self.__dict__))


# ---------------------------------------------------------------------------- units


@dataclass(frozen=True)
class _Quantity:
    """A physical quantity: its SI unit and the units accepted for it.

    ``factors`` maps a normalised unit (see :func:`_norm_unit`) to ``(mul, div, offset)``:
    ``si = value * mul / div + offset`` (division keeps 5 % → 0.05 and 6 mm/min → 1e-4 m/s
    exactly rounded).
    """

    label: str
    si: str
    shown: tuple[str, ...]
    factors: dict[str, tuple[float, float, float]]
    default: str | None  # unit assumed when none is given; None: a unit is required


def _quantity(label: str, si: str, default: str | None, *entries) -> _Quantity:
    shown, factors = [], {}
    for names, mul, div, *offset in entries:
        for n in names:
            shown.append(n)
            factors[_norm_unit(n)] = (float(mul), float(div), float(offset[0]) if offset else 0.0)
    return _Quantity(label, si, tuple(shown), factors, default)


def _norm_unit(unit: str) -> str:
    """Spelling-independent key of a unit: lower case, µ → u, no spaces/^/°, _per_ → /."""
    u = unit.strip().replace("µ", "u").replace("μ", "u").replace("°", "")
    u = re.sub(r"\s+", "", u).replace("^", "").lower()
    u = u.replace("percent", "%").replace("pct", "%")
    if u.startswith("per_"):
        u = "1/" + u[4:]
    return u.replace("_per_", "/")


_STRAIN = _quantity("strain", "-", "-", (("-", "1", "mm/mm", "m/m"), 1, 1), (("%", "percent"), 1, 100))
_STRESS = _quantity(
    "stress",
    "Pa",
    None,
    (("Pa", "N/m^2", "N/m2"), 1, 1),
    (("kPa", "kN/m^2"), 1000, 1),
    (("MPa", "N/mm^2", "N/mm2"), 1e6, 1),
    (("GPa",), 1e9, 1),
)
_SPEED = _quantity(
    "speed",
    "m/s",
    None,
    (("m/s", "m_per_s"), 1, 1),
    (("cm/s",), 1, 100),
    (("mm/s", "mm_per_s"), 1, 1000),
    (("mm/min", "mm_per_min"), 1, 60000),
    (("um/s", "µm/s", "um_per_s"), 1, 1e6),
    (("m/min",), 1, 60),
)
_RATE = _quantity(
    "strain rate",
    "1/s",
    None,
    (("1/s", "s^-1", "/s", "per_s"), 1, 1),
    (("%/s",), 1, 100),
    (("1/min", "min^-1"), 1, 60),
    (("%/min",), 1, 6000),
)
_LENGTH = _quantity("length", "m", None, (("m",), 1, 1), (("cm",), 1, 100), (("mm",), 1, 1000), (("um", "µm"), 1, 1e6))
_TEMPERATURE = _quantity(
    "temperature", "degC", None, (("degC", "C", "°C", "celsius"), 1, 1), (("K", "kelvin"), 1, 1, -273.15)
)
_FRACTION = _quantity("fraction", "-", "-", (("-", "1"), 1, 1), (("%", "percent"), 1, 100))
_TIME = _quantity("time", "s", "s", (("s",), 1, 1), (("ms",), 1, 1000), (("min",), 60, 1), (("h",), 3600, 1))

#: Per-test conditions, keyed by the scenario parameter they set; values in SI
#: (temperature in °C, the unit of the scenario's ``temperature_C``).
_CONDITIONS: dict[str, _Quantity] = {
    "platen_speed": _SPEED,
    "strain_rate": _RATE,
    "radius": _LENGTH,
    "width": _LENGTH,
    "height": _LENGTH,
    "thickness": _LENGTH,
    "temperature_C": _TEMPERATURE,
    "relative_humidity": _FRACTION,
    "porosity": _FRACTION,
    "seating_stress": _STRESS,
}
#: The unit each condition is stored in: ``{"platen_speed": "m/s", "radius": "m", ...}``.
CONDITION_UNITS: dict[str, str] = {k: q.si for k, q in _CONDITIONS.items()}
_QUANTITIES: dict[str, _Quantity] = {"strain": _STRAIN, "stress": _STRESS, "time": _TIME, **_CONDITIONS}

# normalised column name → (canonical name, unit implied by the name when none is given)
_NAMES: dict[str, tuple[str, str | None]] = {
    "test_id": ("test_id", None),
    "test": ("test_id", None),
    "path": ("path", None),
    **{k.lower(): (k, None) for k in _QUANTITIES},
    "temperature": ("temperature_C", None),
    "temperature_c": ("temperature_C", "degC"),
    "normal_stress": ("seating_stress", None),
}
# prefixes of the ``name_unit`` spelling, longest first (strain_rate before strain)
_PREFIXES = sorted((n for n, (c, _) in _NAMES.items() if c in _QUANTITIES), key=len, reverse=True)


def _norm_name(name: str) -> str:
    return re.sub(r"[\s\-]+", "_", name.strip()).lower()


def _factor(name: str, unit: str | None) -> tuple[float, float, float]:
    """``(mul, div, offset)`` that take ``name``'s values in ``unit`` to SI; raises if unknown."""
    q = _QUANTITIES[name]
    if unit is None or not unit.strip():
        if q.default is None:
            raise MeasuredDataError(name, f"no unit given; write e.g. '{name} [{q.si}]'")
        unit = q.default
    if unit.strip() == "mPa":
        raise MeasuredDataError(name, "unit 'mPa' is millipascal; write 'MPa' (megapascal) or 'Pa' if that was meant")
    f = q.factors.get(_norm_unit(unit))
    if f is None:
        raise MeasuredDataError(name, f"unknown {q.label} unit {unit.strip()!r}; accepted: {', '.join(q.shown)}")
    return f


def _to_si(values, f: tuple[float, float, float]) -> np.ndarray:
    mul, div, off = f
    a = np.asarray(values, dtype=np.float64)
    if mul != 1.0:
        a = a * mul
    if div != 1.0:
        a = a / div
    return a + off if off else a


# ---------------------------------------------------------------------------- data classes


@dataclass(eq=False)
class MeasuredTest:
    """One measured compression curve, in SI.

    - ``id``: test id (str).
    - ``strain`` [-]: float64, engineering strain Δh/H0 as a fraction (never %).
    - ``stress`` [Pa]: float64, compressive positive.
    - ``path``: per point ``"loading"`` or ``"unloading"`` (dtype ``<U9``); ``None`` → all loading.
    - ``conditions``: experimental conditions keyed by scenario parameter name, in SI
      (:data:`CONDITION_UNITS`): ``{"platen_speed": 1e-4 (m/s), "strain_rate": 0.01 (1/s),
      "radius": 2e-4 (m)}``; temperature in °C (``temperature_C``).

    Construction copies the arrays and checks their lengths and the path values; the
    curve checks (monotonic strain, ≥ 3 loading points) are done by the loaders.
    """

    id: str
    strain: np.ndarray
    stress: np.ndarray
    path: np.ndarray | None = None
    conditions: dict[str, float] = field(default_factory=dict)

    def __post_init__(self):
        self.id = str(self.id)
        self.strain = np.array(self.strain, dtype=np.float64).reshape(-1)
        self.stress = np.array(self.stress, dtype=np.float64).reshape(-1)
        n = self.strain.size
        if self.stress.size != n:
            raise MeasuredDataError("stress", f"{self.stress.size} values but strain has {n}", test_id=self.id)
        if self.path is None:
            self.path = np.full(n, LOADING, dtype="<U9")
        else:
            p = [str(v) for v in np.asarray(self.path, dtype=object).reshape(-1)]
            bad = sorted(set(p) - {LOADING, UNLOADING})
            if bad:
                raise MeasuredDataError(
                    "path", f"unknown value {bad[0]!r}; accepted: {LOADING}, {UNLOADING}", test_id=self.id
                )
            if len(p) != n:
                raise MeasuredDataError("path", f"{len(p)} values but strain has {n}", test_id=self.id)
            self.path = np.array(p, dtype="<U9")
        self.conditions = {str(k): float(v) for k, v in self.conditions.items()}

    def loading(self) -> MeasuredTest:
        """A copy restricted to the loading points (strain [-], stress [Pa]; same conditions)."""
        m = self.path == LOADING
        return MeasuredTest(self.id, self.strain[m], self.stress[m], self.path[m], dict(self.conditions))

    @property
    def max_strain(self) -> float:
        """Largest strain of the test [-] (fraction); 0.0 for a test without points."""
        return float(self.strain.max()) if self.strain.size else 0.0


@dataclass(eq=False)
class MeasuredSet:
    """The tests of one measured file (SI inside); ``source`` is the file name or ``"<text>"``."""

    tests: list[MeasuredTest]
    source: str = ""

    def __len__(self) -> int:
        return len(self.tests)

    def __iter__(self) -> Iterator[MeasuredTest]:
        return iter(self.tests)

    def by_id(self, test_id: str) -> MeasuredTest:
        """The test with id ``test_id`` (compared as str); ``KeyError`` listing the ids if none."""
        for t in self.tests:
            if t.id == str(test_id):
                return t
        raise KeyError(
            f"no test {str(test_id)!r} in {self.source or 'the measured set'}; tests: {', '.join(t.id for t in self.tests)}"
        )

    def to_json(self) -> dict:
        """JSON-safe dict in SI (strain [-], stress [Pa], conditions in :data:`CONDITION_UNITS`).

        ``parse_measured(json.dumps(ms.to_json()), "json")`` gives the same tests back.
        """
        used = [k for k in _CONDITIONS if any(k in t.conditions for t in self.tests)]
        return {
            "source": self.source,
            "units": {"strain": "-", "stress": "Pa", **{k: CONDITION_UNITS[k] for k in used}},
            "tests": [
                {
                    "id": t.id,
                    "strain": [float(v) for v in t.strain],
                    "stress": [float(v) for v in t.stress],
                    "path": [str(v) for v in t.path],
                    "conditions": {k: float(v) for k, v in t.conditions.items()},
                }
                for t in self.tests
            ],
        }


# ---------------------------------------------------------------------------- shared checks


def _check_curve(
    test_id: str, strain: np.ndarray, stress: np.ndarray, path: list[str], rows: list[int], row_label: str
) -> None:
    """Curve checks on one test's values (in the file's units; the conversions keep order and sign)."""
    for k, s in enumerate(strain):
        if s < 0:
            raise MeasuredDataError(
                "strain",
                f"negative ({s:g}); compressive strain is positive",
                test_id=test_id,
                row=rows[k],
                row_label=row_label,
            )
    load = [k for k, p in enumerate(path) if p == LOADING]
    if len(load) < 3:
        raise MeasuredDataError("strain", f"{len(load)} loading point(s); need at least 3", test_id=test_id)
    prev_load = None
    for k, p in enumerate(path):
        if p == LOADING:
            if prev_load is not None and not strain[k] > strain[prev_load]:
                raise MeasuredDataError(
                    "strain",
                    f"loading strain not strictly increasing ({strain[k]:g} after {strain[prev_load]:g} at {row_label} {rows[prev_load]})",
                    test_id=test_id,
                    row=rows[k],
                    row_label=row_label,
                )
            prev_load = k
        elif k > 0 and strain[k] > strain[k - 1]:
            raise MeasuredDataError(
                "strain",
                f"unloading strain increases ({strain[k]:g} after {strain[k - 1]:g} at {row_label} {rows[k - 1]})",
                test_id=test_id,
                row=rows[k],
                row_label=row_label,
            )
    if not np.max(stress[load]) > 0:
        raise MeasuredDataError(
            "stress", "no positive value on loading; compressive stress must be positive", test_id=test_id
        )


def _path_value(text: Any, test_id: str | None, row: int, row_label: str) -> str:
    p = _PATH_VALUES.get(str(text).strip().lower()) if isinstance(text, str) else None
    if p is None:
        raise MeasuredDataError(
            "path",
            f"unknown value {text!r}; accepted: loading, unloading, load, unload",
            test_id=test_id,
            row=row,
            row_label=row_label,
        )
    return p


# ---------------------------------------------------------------------------- CSV


def _csv_number(text: str, name: str, test_id: str | None, row: int) -> float:
    if text == "":
        raise MeasuredDataError(name, "empty value", test_id=test_id, row=row)
    try:
        v = float(text)
    except ValueError:
        raise MeasuredDataError(name, f"not a number ({text!r})", test_id=test_id, row=row) from None
    if not math.isfinite(v):
        raise MeasuredDataError(name, f"not finite ({text!r})", test_id=test_id, row=row)
    return v


def _csv_column(header: str) -> tuple[str | None, str | None]:
    """``(canonical name or None if unknown, unit or None)`` of one header cell."""
    h = header.strip()
    m = re.match(r"^(.*?)\s*[\[(]\s*(.*?)\s*[\])]\s*$", h)
    if m:
        known = _NAMES.get(_norm_name(m.group(1)))
        if known is None:
            return None, None
        return known[0], (m.group(2) or known[1])
    norm = _norm_name(h)
    if norm in _NAMES:
        return _NAMES[norm]
    for prefix in _PREFIXES:
        if norm.startswith(prefix + "_"):
            rest = h[len(prefix) + 1 :] if len(norm) == len(h) else norm[len(prefix) + 1 :]
            return _NAMES[prefix][0], rest
    return None, None


def _parse_csv(text: str) -> list[MeasuredTest]:
    lines = text.splitlines()
    i = 0
    while i < len(lines) and (not lines[i].strip() or lines[i].lstrip().startswith("#")):
        i += 1
    if i == len(lines):
        raise MeasuredDataError("file", "empty (no header line)")
    head = lines[i]
    delim = "," if "," in head else ";" if ";" in head else "\t" if "\t" in head else ","
    header = next(csv.reader([head], delimiter=delim))

    cols: dict[str, tuple[int, str]] = {}  # canonical name → (cell index, header text)
    factors: dict[str, tuple[float, float, float]] = {}
    for j, h in enumerate(header):
        name, unit = _csv_column(h)
        if name is None:
            continue  # unknown column: ignored
        if name in cols:
            raise MeasuredDataError(name, f"duplicate column ({cols[name][1].strip()!r} and {h.strip()!r})", row=i + 1)
        cols[name] = (j, h)
        if name in _QUANTITIES:
            try:
                factors[name] = _factor(name, unit)
            except MeasuredDataError as e:
                if unit is None or not unit.strip():  # the CSV wording of "no unit"
                    e.reason = f"no unit in the header; write e.g. '{name} [{_QUANTITIES[name].si}]'"
                e.row = i + 1
                raise
    for need in ("strain", "stress"):
        if need not in cols:
            raise MeasuredDataError(
                need,
                f"missing column; the header needs e.g. '{need} [{_QUANTITIES[need].si}]' (header: {', '.join(c.strip() for c in header)})",
                row=i + 1,
            )
    conds = [k for k in _CONDITIONS if k in cols]

    groups: dict[str, dict[str, list]] = {}
    for lineno in range(i + 2, len(lines) + 1):
        line = lines[lineno - 1]
        if not line.strip():
            continue
        cells = [c.strip() for c in next(csv.reader([line], delimiter=delim))]
        if not any(cells):
            continue

        def cell(name: str, cells: list[str] = cells) -> str:
            j = cols[name][0]
            return cells[j] if j < len(cells) else ""

        tid = cell("test_id") if "test_id" in cols else "1"
        if tid == "":
            raise MeasuredDataError("test_id", "empty value", row=lineno)
        g = groups.setdefault(tid, {"rows": [], "strain": [], "stress": [], "path": [], **{k: [] for k in conds}})
        g["rows"].append(lineno)
        g["path"].append(_path_value(cell("path"), tid, lineno, "row") if "path" in cols else LOADING)
        g["strain"].append(_csv_number(cell("strain"), "strain", tid, lineno))
        g["stress"].append(_csv_number(cell("stress"), "stress", tid, lineno))
        for k in conds:
            c = cell(k)
            if c != "":
                g[k].append((lineno, _csv_number(c, k, tid, lineno)))
    if not groups:
        raise MeasuredDataError("file", "no data rows below the header")

    tests = []
    for tid, g in groups.items():
        strain, stress = np.array(g["strain"]), np.array(g["stress"])
        _check_curve(tid, strain, stress, g["path"], g["rows"], "row")
        conditions = {}
        for k in conds:
            if not g[k]:
                continue
            r0, v0 = g[k][0]
            for r, v in g[k]:
                if not math.isclose(v, v0, rel_tol=1e-12, abs_tol=0.0):
                    hint = (
                        " (the one stress at which the test starts: a shear test's varying normal stress is not this)"
                        if k == "seating_stress"
                        else ""
                    )
                    raise MeasuredDataError(
                        k,
                        f"not constant within the test ({v0:g} at row {r0}, {v:g} at row {r}){hint}",
                        test_id=tid,
                        row=r,
                    )
            conditions[k] = float(_to_si(v0, factors[k]))
        tests.append(
            MeasuredTest(
                tid,
                _to_si(strain, factors["strain"]),
                _to_si(stress, factors["stress"]),
                np.array(g["path"]),
                conditions,
            )
        )
    return tests


# ---------------------------------------------------------------------------- JSON


def _json_units(obj: Any, test_id: str | None) -> dict[str, str]:
    """A ``"units"`` object → ``{canonical name: unit}``; unknown keys are ignored."""
    if obj is None:
        return {}
    if not isinstance(obj, dict):
        raise MeasuredDataError("units", 'not an object (expected e.g. {"stress": "kPa"})', test_id=test_id)
    out = {}
    for k, v in obj.items():
        known = _NAMES.get(_norm_name(str(k)))
        if known is None or known[0] not in _QUANTITIES:
            continue
        if not isinstance(v, str):
            raise MeasuredDataError(str(k), f"unit must be a string; got {v!r}", test_id=test_id)
        out[known[0]] = v
    return out


def _json_number(v: Any, name: str, test_id: str, point: int | None) -> float:
    ok = isinstance(v, (int, float)) and not isinstance(v, bool)
    if not ok or not math.isfinite(v):
        what = "null" if v is None else repr(v)
        reason = f"not finite ({what})" if ok else f"not a number ({what})"
        raise MeasuredDataError(name, reason, test_id=test_id, row=point, row_label="point")
    return float(v)


def _json_test(t: Any, index: int, top_units: dict[str, str]) -> MeasuredTest:
    if not isinstance(t, dict):
        raise MeasuredDataError("tests", f"entry {index + 1} is not an object")
    raw_id = t.get("id", index + 1)
    if isinstance(raw_id, bool) or not isinstance(raw_id, (str, int)) or not str(raw_id).strip():
        raise MeasuredDataError("id", f"entry {index + 1}: must be a non-empty string or an integer; got {raw_id!r}")
    tid = str(raw_id).strip()
    units = {**top_units, **_json_units(t.get("units"), tid)}

    values = {}
    for name in ("strain", "stress"):
        v = t.get(name)
        if v is None:
            raise MeasuredDataError(name, "missing (expected a list of numbers)", test_id=tid)
        if not isinstance(v, list):
            raise MeasuredDataError(name, f"not a list of numbers; got {type(v).__name__}", test_id=tid)
        values[name] = np.array([_json_number(x, name, tid, k + 1) for k, x in enumerate(v)], dtype=np.float64)
    n = values["strain"].size
    if values["stress"].size != n:
        raise MeasuredDataError("stress", f"{values['stress'].size} values but strain has {n}", test_id=tid)
    f_strain, f_stress = (_with_test(lambda q=q: _factor(q, units.get(q)), tid) for q in ("strain", "stress"))

    p = t.get("path")
    if p is None:
        path = [LOADING] * n
    elif not isinstance(p, list) or len(p) != n:
        raise MeasuredDataError("path", f"must be a list of {n} values (one per point)", test_id=tid)
    else:
        path = [_path_value(x, tid, k + 1, "point") for k, x in enumerate(p)]
    _check_curve(tid, values["strain"], values["stress"], path, list(range(1, n + 1)), "point")

    c = t.get("conditions", {})
    if c is None:
        c = {}
    if not isinstance(c, dict):
        raise MeasuredDataError("conditions", 'not an object (expected e.g. {"platen_speed": 0.1})', test_id=tid)
    conditions: dict[str, float] = {}
    for key, v in c.items():
        known = _NAMES.get(_norm_name(str(key)))
        if known is None or known[0] not in _CONDITIONS:
            raise MeasuredDataError(str(key), f"unknown condition; accepted: {', '.join(_CONDITIONS)}", test_id=tid)
        name = known[0]
        if name in conditions:
            raise MeasuredDataError(name, "duplicate condition", test_id=tid)
        x = _json_number(v, name, tid, None)
        unit = units.get(name, known[1])
        f = _with_test(lambda name=name, unit=unit: _factor(name, unit), tid)
        conditions[name] = float(_to_si(x, f))
    return MeasuredTest(
        tid, _to_si(values["strain"], f_strain), _to_si(values["stress"], f_stress), np.array(path), conditions
    )


def _with_test(fn, test_id: str):
    try:
        return fn()
    except MeasuredDataError as e:
        e.test_id = test_id
        if e.reason.startswith("no unit given"):
            e.reason = f'no unit; give it in "units", e.g. {{"{e.field}": "{_QUANTITIES[e.field].si}"}}'
        raise


def _parse_json(text: str) -> list[MeasuredTest]:
    if not text.strip():
        raise MeasuredDataError("file", "empty")
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise MeasuredDataError("file", f"not valid JSON ({e})") from None
    top_units: dict[str, str] = {}
    if isinstance(doc, dict):
        if "tests" not in doc:
            raise MeasuredDataError("tests", 'missing; expected {"tests": [...]} or a list of tests')
        top_units = _json_units(doc.get("units"), None)
        entries = doc["tests"]
    elif isinstance(doc, list):
        entries = doc
    else:
        raise MeasuredDataError("file", 'expected an object with "tests" or a list of tests')
    if not isinstance(entries, list):
        raise MeasuredDataError("tests", "not a list")
    if not entries:
        raise MeasuredDataError("tests", "empty (no tests)")
    tests, seen = [], set()
    for k, t in enumerate(entries):
        mt = _json_test(t, k, top_units)
        if mt.id in seen:
            raise MeasuredDataError("id", "duplicate test id", test_id=mt.id)
        seen.add(mt.id)
        tests.append(mt)
    return tests


# ---------------------------------------------------------------------------- public entry points


def parse_measured(text: str | bytes, fmt: str, source: str = "<text>") -> MeasuredSet:
    """Measured curves from ``text`` in ``fmt`` (``"csv"`` or ``"json"``, see the module doc) → SI.

    Result: strain [-] (fraction), stress [Pa] (compressive positive), conditions in
    :data:`CONDITION_UNITS`. ``source`` names the data in messages and in the result.
    ``bytes`` are decoded as UTF-8 (Windows-1252 if that fails). Raises
    :class:`MeasuredDataError`.
    """
    if isinstance(text, (bytes, bytearray)):
        text = _decode(bytes(text))
    text = text.lstrip("\ufeff")
    parser = {"csv": _parse_csv, "json": _parse_json}.get(str(fmt).lower().lstrip("."))
    try:
        if parser is None:
            raise MeasuredDataError("file", f"unknown format {fmt!r}; expected 'csv' or 'json'")
        tests = parser(text)
    except MeasuredDataError as e:
        if not e.source:
            e.source = source
        raise
    return MeasuredSet(tests, source)


def _decode(raw: bytes) -> str:
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        return raw.decode("cp1252", errors="replace")  # spreadsheet exports on Windows (µ as 0xB5)


def load_measured(path: str | Path) -> MeasuredSet:
    """Measured curves from a ``.csv`` or ``.json`` file (by extension) → :class:`MeasuredSet` in SI.

    Strain [-], stress [Pa], conditions in :data:`CONDITION_UNITS`; ``source`` is the file
    name. A missing file or another extension raises :class:`MeasuredDataError` (field ``file``).
    """
    p = Path(path)
    ext = p.suffix.lower()
    if ext not in (".csv", ".json"):
        raise MeasuredDataError("file", f"unknown extension {p.suffix!r}; expected .csv or .json", source=p.name)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise MeasuredDataError("file", f"not found ({p})", source=p.name) from None
    return parse_measured(_decode(raw), ext[1:], source=p.name)


def write_measured_csv(ms: MeasuredSet, path: str | Path) -> Path:
    """Write ``ms`` as CSV with an SI header, readable by :func:`load_measured`; returns the path.

    Columns: ``test_id, path, strain [-], stress [Pa]`` and one column per condition any
    test has, in its SI unit (``platen_speed [m/s]``, ``radius [m]``, ``temperature_C [degC]``,
    ...); a test without that condition leaves the cells blank. Values are written with
    ``repr`` so they read back bit for bit.
    """
    p = Path(path)
    used = [k for k in _CONDITIONS if any(k in t.conditions for t in ms.tests)]
    for t in ms.tests:
        for k in t.conditions:
            if k not in _CONDITIONS:
                raise MeasuredDataError(
                    k, f"unknown condition, cannot be written; accepted: {', '.join(_CONDITIONS)}", test_id=t.id
                )
    with p.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["test_id", "path", "strain [-]", "stress [Pa]"] + [f"{k} [{CONDITION_UNITS[k]}]" for k in used])
        for t in ms.tests:
            cond = [repr(float(t.conditions[k])) if k in t.conditions else "" for k in used]
            for e, s, pth in zip(t.strain, t.stress, t.path):
                w.writerow([t.id, str(pth), repr(float(e)), repr(float(s))] + cond)
    return p
