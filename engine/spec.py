"""Study specs: what ``gelsweep submit`` sends and ``gelsweep run SPEC.yaml`` runs, and their
expansion into validated cases (pydantic only: the engine's CLI and the service share it).

A spec names a scenario, ``base`` parameters, ``sweep`` axes and how they combine::

    scenario: compression
    base: {particles: 150}
    sweep:
      cor: [0.2, 0.4, 0.6, 0.8, 1.0]          # a list of values
      friction: {start: 0.0, stop: 0.5, num: 3}  # or a linear range (num points, ends included)
    combine: grid        # grid (every combination) | zip (axes side by side, equal lengths)
    seeds: 2             # random packings per parameter set: seeds 0..seeds-1

Errors are :class:`SpecError` with the field's path (``["sweep", "cor", 2]``) and reason.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, StrictInt, model_validator

Scalar = float | int | str | bool
MAX_SNAPSHOT_EVERY = 1_000_000  # curve samples between snapshots [-]; more than any case takes


class SpecError(ValueError):
    """A rejected spec: ``errors`` is a list of ``{"loc": [...], "msg": ...}`` (paths into the body)."""

    def __init__(self, errors: list[dict]):
        self.errors = errors
        super().__init__("; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in errors))

    @classmethod
    def at(cls, loc: list, msg: str) -> SpecError:
        return cls([{"loc": list(loc), "msg": msg, "type": "value_error"}])


class LoneSurrogate(ValueError):
    """A text of the body holds a lone surrogate; ``loc`` is its path in the body (``"<key>"``: a key there)."""

    def __init__(self, loc: list):
        self.loc = loc
        super().__init__("text holds a lone surrogate (an escape such as \\ud800 with no pair), which is not Unicode")


def lone_surrogate(value: Any, loc: tuple = ()) -> list | None:
    """The path in ``value`` (keys included) of a text holding a lone surrogate, or None.

    JSON may escape one (``"\\ud800"``) but it is no Unicode character: it can neither be
    stored nor sent back as UTF-8, so such a body is refused before anything reads it.
    """
    if isinstance(value, str):
        try:
            value.encode("utf-8")
        except UnicodeEncodeError:
            return list(loc)
        return None
    items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
    for k, v in items:
        if isinstance(k, str) and lone_surrogate(k) is not None:
            return [*loc, "<key>"]
        where = lone_surrogate(v, (*loc, k))
        if where is not None:
            return where
    return None


class UnicodeBody(BaseModel):
    """A request body whose every text (keys too) is valid Unicode."""

    @model_validator(mode="before")
    @classmethod
    def _valid_unicode(cls, data: Any) -> Any:
        where = lone_surrogate(data)
        if where is not None:
            raise LoneSurrogate(where)
        return data


class RangeAxis(BaseModel):
    """``num`` evenly spaced values from ``start`` to ``stop``, both included (units of the parameter)."""

    model_config = ConfigDict(extra="forbid")
    start: float
    stop: float
    num: StrictInt


class StudySpec(UnicodeBody):
    """A parametric study; parameter values in SI units (see ``GET /scenarios``)."""

    model_config = ConfigDict(extra="forbid")

    scenario: str = Field(min_length=1, max_length=100, description="scenario name, from GET /scenarios")
    name: str = Field("", max_length=200)
    base: dict[str, Any] = Field(default_factory=dict, description="parameters shared by every case")
    sweep: dict[str, Any] = Field(default_factory=dict, description="axis name → list of values or {start, stop, num}")
    combine: Literal["grid", "zip"] = "grid"
    seeds: Annotated[StrictInt, Field(ge=1, le=1000)] = 1
    tags: list[Annotated[str, Field(min_length=1, max_length=64)]] = Field(default_factory=list)
    snapshots: Annotated[StrictInt, Field(ge=0, le=MAX_SNAPSHOT_EVERY)] = Field(
        0,
        description="keep each case's particles as VTK files (a .pvd time series of .vtu files) every this many "
        "curve samples [-], downloadable per case; 0: none. Compression and extrusion take them",
    )
    packings: dict[str, str] = Field(
        default_factory=dict,
        description="packing name → its CSV text (columns x,y,r "
        "[m]); a case's `packing` parameter names one (or a file of the server's packing "
        "folder, where the operator configured one); stored with the study",
    )


@dataclass
class CaseSpec:
    """One expanded case: full validated parameters, its seed and where each swept value came from."""

    params: dict[str, Any]
    seed: int
    origin: dict[str, int]  # axis name → index of its value in that axis


def _finite(v: float | int) -> bool:
    try:
        return math.isfinite(v)  # an int too large for a float raises OverflowError
    except OverflowError:
        return False


def _range_axis(name: str, raw: dict) -> tuple[float, float, int]:
    """A validated ``{start, stop, num}`` axis as (start, stop, num)."""
    loc = ["sweep", name]
    unknown = sorted(set(raw) - {"start", "stop", "num"})
    if unknown:
        raise SpecError.at(loc + [unknown[0]], "unknown key; a range is {start, stop, num}")
    for key in ("start", "stop", "num"):
        if key not in raw:
            raise SpecError.at(loc + [key], "missing; a range is {start, stop, num}")
    for key in ("start", "stop"):
        v = raw[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not _finite(v):
            raise SpecError.at(loc + [key], f"expected a finite number, got {v!r}")
    num = raw["num"]
    if isinstance(num, bool) or not isinstance(num, int):
        raise SpecError.at(loc + ["num"], f"expected a whole number, got {num!r}")
    if num < 1:
        raise SpecError.at(loc + ["num"], f"must be >= 1 (an axis needs at least one value); got {num}")
    return float(raw["start"]), float(raw["stop"]), num


def axis_length(name: str, raw: Any) -> int:
    """Number of values of one sweep axis, without listing a range's values."""
    if isinstance(raw, dict):
        return _range_axis(name, raw)[2]
    return len(axis_values(name, raw))


def axis_values(name: str, raw: Any) -> list:
    """The values of one sweep axis; SpecError with the path on a bad axis."""
    loc = ["sweep", name]
    if isinstance(raw, dict):
        start, stop, num = _range_axis(name, raw)
        if num == 1:
            return [start]
        # start + (stop - start)·i/(num - 1) rounds past the end point (0.2 → 1.0 in 4 steps gave
        # 1.0000000000000002, over the bound of cor): the ends are given exactly and the inner
        # values are held between them
        lo, hi = min(start, stop), max(start, stop)
        inner = [min(hi, max(lo, start + (stop - start) * i / (num - 1))) for i in range(1, num - 1)]
        return [start, *inner, stop]
    if isinstance(raw, list):
        if not raw:
            raise SpecError.at(loc, "empty axis; give at least one value")
        for i, v in enumerate(raw):
            if not isinstance(v, (int, float, str, bool)):
                raise SpecError.at(loc + [i], f"expected a number, text or boolean, got {type(v).__name__}")
        return list(raw)
    raise SpecError.at(loc, f"expected a list of values or {{start, stop, num}}, got {type(raw).__name__}")


def count_cases(spec: StudySpec) -> int:
    """Number of cases the spec expands to (seeds included), without expanding it."""
    lengths = [axis_length(n, a) for n, a in spec.sweep.items()]  # a range's num is not listed: {num: 1e12} is cheap
    if spec.combine == "zip" and len(set(lengths)) > 1:
        desc = ", ".join(f"{n}: {k}" for n, k in zip(spec.sweep, lengths))
        raise SpecError.at(["sweep"], f"zip needs axes of equal length; got {desc}")
    if not lengths:
        combos = 1
    elif spec.combine == "zip":
        combos = lengths[0]
    else:
        combos = math.prod(lengths)
    return combos * spec.seeds


def expand(spec: StudySpec, scenario, max_cases: int) -> list[CaseSpec]:
    """Validate ``spec`` against ``scenario`` and list its cases (grid order: last axis fastest)."""
    overlap = sorted(set(spec.base) & set(spec.sweep))
    if overlap:
        raise SpecError.at(["sweep", overlap[0]], "also given in base; a parameter is either fixed or swept")
    if spec.snapshots and not getattr(scenario, "takes_snapshots", False):
        raise SpecError.at(
            ["snapshots"],
            f"scenario {spec.scenario} has no curve sample points to take snapshots at; "
            "compression and extrusion take them (use 0 here)",
        )
    n = count_cases(spec)
    if n > max_cases:
        raise SpecError.at(
            ["sweep"], f"study has {n} cases (seeds included); the limit is {max_cases} (GELSWEEP_MAX_CASES)"
        )
    axes = {name: axis_values(name, raw) for name, raw in spec.sweep.items()}
    names = list(axes)
    if spec.combine == "zip" and names:
        index_sets = [tuple([i] * len(names)) for i in range(len(axes[names[0]]))]
    else:
        index_sets = list(itertools.product(*(range(len(axes[a])) for a in names)))
    cases, errors, seen = [], [], set()
    for idx in index_sets:
        origin = dict(zip(names, idx))
        values = dict(spec.base)
        values.update({a: axes[a][i] for a, i in origin.items()})
        try:
            params = scenario.validate(values)
        except Exception as exc:  # gelsweep.engine.params.ParamError: .field, .reason
            field = getattr(exc, "field", None)
            reason = getattr(exc, "reason", str(exc))
            loc = locate(field, origin, spec)
            if tuple(loc) not in seen:
                seen.add(tuple(loc))
                errors.append({"loc": loc, "msg": reason, "type": "value_error"})
            if len(errors) >= 20:
                break
            continue
        for seed in range(spec.seeds):
            cases.append(CaseSpec(params=params, seed=seed, origin=origin))
    if errors:
        raise SpecError(errors)
    return cases


def locate(field: str | None, origin: dict[str, int], spec: StudySpec) -> list:
    if field in origin:
        return ["sweep", field, origin[field]]  # index of the value in its axis (list or range)
    if field in spec.base:
        return ["base", field]
    if field is None:
        return ["base"]
    # a cross-field check on a default value, or an unknown name: point at base.<field>
    return ["base", field]


def load_spec_file(path) -> StudySpec:
    """A YAML (or JSON) spec file as a StudySpec; SpecError with the field's path if it is not one."""
    from pathlib import Path

    import yaml
    from pydantic import ValidationError

    text = Path(path).read_text(encoding="utf-8")
    try:
        data = yaml.safe_load(text)  # JSON is YAML
    except yaml.YAMLError as e:
        where = getattr(e, "problem_mark", None)
        at = f" at line {where.line + 1}, column {where.column + 1}" if where is not None else ""
        raise SpecError.at([], f"not valid YAML{at}: {getattr(e, 'problem', None) or e}") from None
    if not isinstance(data, dict):
        raise SpecError.at([], "a study spec is a mapping (scenario, base, sweep, ...)")
    try:
        return StudySpec.model_validate(data)
    except ValidationError as e:
        raise SpecError(
            [{"loc": list(err["loc"]), "msg": err["msg"], "type": err["type"]} for err in e.errors()]
        ) from None
