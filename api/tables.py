"""Tidy tables of a study's results: one row per case, or one row per point of a series."""

from __future__ import annotations

import csv
import io
import re
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session, joinedload

from gelsweep.db.models import Case, Result, Study

from .schemas import Column, Table

_BASE = r"Pa|kPa|MPa|N|m|mm|um|s|ms|kg|J|W|m2|m3|rad|deg|Hz|K"
# a trailing unit in a name (engine convention): modulus_Pa, wall_time_s, force_N; a rate as
# ``_per_``: strain_rate_per_s (1/s), platen_speed_used_m_per_s (m/s), extrusion_rate_kg_per_s;
# the older compact spellings flow_m3_s, speed_m_s (m3/s, m/s)
_UNIT_SUFFIX = re.compile(
    rf"(?:_(?P<num>{_BASE}))?_per_(?P<den>{_BASE})$|_(?P<compact>N_m|kg_s|m_s|m3_s|rad_s)$|_(?P<unit>{_BASE})$"
)


def unit_of(name: str) -> str:
    """Unit carried by a metric or column name (engine convention); names without a suffix are dimensionless."""
    m = _UNIT_SUFFIX.search(name)
    if m is None:
        return "-"
    if m["den"]:
        return f"{m['num'] or '1'}/{m['den']}"
    if m["compact"]:
        return m["compact"].replace("_", "/", 1)
    return m["unit"]


def header(name: str, unit: str, named: bool) -> str:
    """CSV header: ``cor [-]``; names that already end in their unit (``stress_Pa``) stay as they are."""
    return name if named else f"{name} [{unit}]"


def study_cases(session: Session, study: Study, with_series: bool = False, status: str | None = None) -> list[Case]:
    """The study's cases in order, with their results (series only when asked for)."""
    q = select(Case).where(Case.study_id == study.id).order_by(Case.index)
    if status:
        q = q.where(Case.status == status)
    if with_series:
        q = q.options(joinedload(Case.result).undefer(Result.series))
    return list(session.scalars(q).unique())


def case_table(session: Session, study: Study, scenario) -> Table:
    """One row per case: id, status, seed, every parameter, every metric."""
    cases = study_cases(session, study)
    units = {p.name: p.unit for p in scenario.params} if scenario is not None else {}
    columns = [
        Column(name="case_id", unit="-", header="case_id"),
        Column(name="status", unit="-", header="status"),
        Column(name="cached", unit="-", header="cached"),
        Column(name="seed", unit="-", header="seed"),
    ]
    param_names = list(cases[0].params) if cases else []
    columns += [Column(name=p, unit=units.get(p, "-"), header=header(p, units.get(p, "-"), False)) for p in param_names]
    metric_names: list[str] = []
    for c in cases:
        for m in c.result.metrics if c.result else {}:
            if m not in metric_names:
                metric_names.append(m)
    # a metric named as a parameter or a fixed column (a scenario whose measured value kept the
    # input's name) must not replace the input in a row nor double a CSV column
    taken = {c.name for c in columns}
    column_of = {m: m if m not in taken else f"{m}_metric" for m in metric_names}
    for m in metric_names:
        u = unit_of(m)
        columns.append(Column(name=column_of[m], unit=u, header=header(column_of[m], u, u != "-")))
    rows = []
    for c in cases:
        row = {"case_id": c.id, "status": c.status, "cached": c.cached, "seed": c.seed}
        row.update({p: c.params.get(p) for p in param_names})
        metrics = c.result.metrics if c.result else {}
        row.update({column_of[m]: metrics.get(m) for m in metric_names})
        rows.append(row)
    return Table(study_id=study.id, table="cases", columns=columns, rows=rows)


def series_table(session: Session, study: Study, name: str, columns_hint: list[str] | None = None) -> Table:
    """One row per point of series ``name`` of every case that has it: case_id, then the series' columns.

    A compression case that failed while loading has its curve to the failure too.
    """
    cases = study_cases(session, study, with_series=True)
    names: list[str] = list(columns_hint or [])
    for c in cases:
        for col in (c.result.series or {}).get(name, {}) if c.result else {}:
            if col not in names:
                names.append(col)
    rows = []
    for c in cases:
        s = (c.result.series or {}).get(name) if c.result else None
        if not s:
            continue
        n = max((len(v) for v in s.values()), default=0)
        for i in range(n):
            row: dict[str, Any] = {"case_id": c.id}
            row.update({col: (s[col][i] if col in s and i < len(s[col]) else None) for col in names})
            rows.append(row)
    cols = [Column(name="case_id", unit="-", header="case_id")]
    for col in names:
        u = unit_of(col)
        cols.append(Column(name=col, unit=u, header=header(col, u, u != "-")))
    return Table(study_id=study.id, table=name, columns=cols, rows=rows)


def to_csv(table: Table) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([c.header for c in table.columns])
    for row in table.rows:
        w.writerow(["" if row.get(c.name) is None else row.get(c.name) for c in table.columns])
    return buf.getvalue()
