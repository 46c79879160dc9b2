"""Per-world ``wp.struct`` arrays from host rows: a scenario's Model (configuration) and State.

A walled scenario describes each world's configuration on the host as a dict of field name →
value (SI units, float64 and Python ints), keeps it there for its metrics, and hands the
device a ``wp.array(dtype=Struct)`` of it; the kernels read named fields, not numbered columns.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

import numpy as np
import warp as wp


def _element(struct, row: Mapping, partial: bool, where: str):
    fields = struct.vars
    unknown = sorted(set(row) - set(fields))
    missing = [] if partial else sorted(set(fields) - set(row))
    if unknown or missing:
        raise ValueError(f"{where}: unknown fields {unknown}, missing fields {missing}")
    s = struct()
    for name, value in row.items():
        if isinstance(value, Mapping):  # a nested struct, as a row of its own
            value = _element(fields[name].type, value, partial, f"{where}.{name}")
        setattr(s, name, value)
    return s


def struct_array(struct, rows: Sequence[Mapping], device, partial: bool = False) -> wp.array:
    """``wp.array(dtype=struct)``, element k from ``rows[k]``: field name → value (a nested struct: a dict).

    Every field is named, unless ``partial`` (the rest are zero, as ``wp.zeros`` leaves them):
    an unknown name, or a missing one in a full row, raises, so a field added to a struct
    cannot stay zero unnoticed. A value converts as a ``wp.struct`` field assignment does: a
    float64 host value to a ``float`` field rounds to float32 as ``numpy.float32`` does, an
    int goes to int32.
    """
    items = [_element(struct, row, partial, f"{struct.key} row {k}") for k, row in enumerate(rows)]
    return wp.array(items, dtype=struct, device=device)


def global_walls(rows: Iterable[Mapping], wall_start: np.ndarray, fields: Sequence[str]) -> list[dict]:
    """Copies of per-world rows whose wall indices ``fields`` (a world's own: 0 its first wall)
    are made global in the batch by each world's first wall ``wall_start[k]``."""
    return [{**row, **{f: int(row[f]) + int(s) for f in fields}} for row, s in zip(rows, wall_start)]
