"""Packings and particle budgets of a submitted study: checked before anything is stored.

A case's ``packing`` parameter names a packing; the service never reads a path from a request.
The name is looked up in the study's own ``packings`` (CSV text uploaded with it), then,
where the operator configured one (``GELSWEEP_PACKING_DIR``), among the files directly in
that folder. Either way the content is parsed at submission (errors name the row, never
quote the content), stored with the study (``spec.packings``), and the case's parameter
becomes ``NAME@sha256:<16 hex>`` so that the result cache tells different contents apart.
The worker hands the stored text to the engine (``Case.inputs``).

Every case's implied particle count (``particles``, the count from porosity, radius and box,
or the packing's rows) is held against ``max_case_particles``, and their sum against
``max_study_particles``.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass
from pathlib import Path

from .spec import CaseSpec, SpecError, StudySpec, locate

NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")
LABEL = "@sha256:"


@dataclass(frozen=True)
class Packing:
    name: str
    text: str
    digest: str
    count: int
    x_range: tuple[float, float]
    y_range: tuple[float, float]

    @property
    def label(self) -> str:
        return f"{self.name}{LABEL}{self.digest[:16]}"


def label_name(label: str) -> tuple[str, str]:
    """(name, digest prefix) of a stored ``packing`` parameter; digest "" for a value without one."""
    name, _, digest = label.partition(LABEL)
    return name, digest


def stored_text(spec: dict, label: str) -> str | None:
    """The packing text a stored study holds for a case's ``packing`` label, or None."""
    name, digest = label_name(label)
    text = (spec.get("packings") or {}).get(name)
    if text is None or not digest or hashlib.sha256(text.encode()).hexdigest()[:16] != digest:
        return None
    return text


def _parse(name: str, text: str, loc: list) -> Packing:
    from gelsweep.engine.genesis import parse_packing
    from gelsweep.engine.params import ParamError

    try:
        x, _ = parse_packing(text)
    except ParamError as e:
        raise SpecError.at(loc, f"packing {name!r}: {e.reason}") from None
    return Packing(
        name,
        text,
        hashlib.sha256(text.encode()).hexdigest(),
        len(x),
        (float(x[:, 0].min()), float(x[:, 0].max())),
        (float(x[:, 1].min()), float(x[:, 1].max())),
    )


class Resolver:
    """Finds, reads and parses the packings a spec's cases name (each once)."""

    def __init__(self, spec: StudySpec, folder: Path | None, max_bytes: int):
        self.spec, self.max_bytes = spec, max_bytes
        self.folder = folder.resolve() if folder is not None else None
        self.found: dict[str, Packing] = {}
        total = 0
        for name, text in spec.packings.items():
            if not NAME.fullmatch(name):
                raise SpecError.at(
                    ["packings", name],
                    "a packing name is 1-100 letters, digits, '.', '_' or '-', starting with a letter or digit",
                )
            total += len(text.encode())
            if total > max_bytes:
                raise SpecError.at(
                    ["packings", name], f"the study's packings are over {max_bytes} bytes (GELSWEEP_MAX_PACKING_BYTES)"
                )

    def get(self, name: str, loc: list) -> Packing:
        if name in self.found:
            return self.found[name]
        if name in self.spec.packings:
            p = _parse(name, self.spec.packings[name], loc)
        else:
            p = _parse(name, self._from_folder(name, loc), loc)
            self.spec.packings[name] = p.text  # stored with the study: it runs as submitted if the file changes
        self.found[name] = p
        return p

    def _from_folder(self, name: str, loc: list) -> str:
        how = "give the packing's CSV text under `packings` and its name here"
        if not NAME.fullmatch(name):
            # a path (or anything not a name): refused without looking at the file system, so the
            # answer says nothing about what exists on the server
            raise SpecError.at(loc, f"not a packing name; {how} (the server reads no paths)")
        if self.folder is None:
            raise SpecError.at(loc, f"no packing {name!r} under `packings`; {how} (this server has no packing folder)")
        path = self.folder / name
        try:
            real = path.resolve(strict=True)
            ok = real.parent == self.folder and real.is_file()  # no symlink out of the folder
            size = real.stat().st_size if ok else 0
        except OSError:
            ok, size = False, 0
        if not ok:
            raise SpecError.at(loc, f"no packing {name!r} under `packings` or in the server's packing folder")
        if size > self.max_bytes:
            raise SpecError.at(
                loc,
                f"packing {name!r} of the server's folder is over {self.max_bytes} bytes (GELSWEEP_MAX_PACKING_BYTES)",
            )
        try:
            return real.read_bytes().decode("utf-8", errors="replace")
        except OSError:
            raise SpecError.at(loc, f"packing {name!r} of the server's folder cannot be read") from None


def resolve_and_count(spec: StudySpec, scenario, cases: list[CaseSpec], settings) -> list[int]:
    """Resolve the cases' packings (their ``packing`` becomes a label) and check the particle limits.

    Returns each case's implied particle count; raises SpecError naming the parameters.
    """
    resolver = Resolver(spec, settings.packing_dir, settings.max_packing_bytes)
    counts: list[int] = []
    errors: list = []
    seen: set = set()
    labelled: dict = {}
    for c in cases:
        try:
            counts.append(_case_count(spec, scenario, c, resolver, settings, labelled))
        except SpecError as e:
            for err in e.errors:
                if tuple(err["loc"]) not in seen:
                    seen.add(tuple(err["loc"]))
                    errors.append(err)
            if len(errors) >= 20:
                break
    if errors:
        raise SpecError(errors)
    total = sum(counts)
    if total > settings.max_study_particles:
        loc = ["seeds"] if spec.seeds > 1 else ["sweep"] if spec.sweep else ["base"]
        raise SpecError.at(
            loc,
            f"the study's {len(cases)} cases (seeds included) imply {total} particles in all, "
            f"up to {max(counts)} a case; the limit is {settings.max_study_particles} "
            f"(GELSWEEP_MAX_STUDY_PARTICLES): fewer seeds or sweep values, fewer particles "
            f"or a larger radius",
        )
    return counts


def _case_count(spec, scenario, c: CaseSpec, resolver: Resolver, settings, labelled: dict) -> int:
    p = c.params
    name = p.get("packing") if isinstance(p.get("packing"), str) else ""
    if name:
        loc = locate("packing", c.origin, spec)
        pk = resolver.get(name, loc)
        key = id(p)
        if key not in labelled:  # the seeds of one parameter set share their dict
            from gelsweep.engine.params import ParamError

            try:
                scenario.check_packing(pk.text)  # the scenario's own format (a periodic cell's sides)
            except ParamError as e:
                raise SpecError.at(loc, f"packing {name!r}: {e.reason}") from None
            for axis, (lo, hi), size in (
                ("width", pk.x_range, p.get("width")),
                ("height", pk.y_range, p.get("height")),
            ):
                if size is not None and (lo < 0 or hi > size):
                    raise SpecError.at(
                        loc,
                        f"packing {name!r}: particle centres span {lo:g}..{hi:g} m, outside "
                        f"the box 0..{axis} ({size:g} m)",
                    )
            labelled[key] = {**p, "packing": pk.label}
        c.params = labelled[key]
        n = pk.count
        field = "packing"
    else:
        n = int(scenario.implied_particles(p))
        field = "particles" if p.get("particles") else "radius"
    if n > settings.max_case_particles:
        what = (
            f"packing {name!r} has {n} particles"
            if name
            else f"particles {p['particles']}"
            if p.get("particles")
            else f"radius {p.get('radius', 0):g} m with porosity {p.get('porosity', 0):g} implies {n} particles"
        )
        raise SpecError.at(
            locate(field, c.origin, spec),
            f"{what} a case; the limit is {settings.max_case_particles} (GELSWEEP_MAX_CASE_PARTICLES)",
        )
    return n
