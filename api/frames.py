"""Result tables as pandas DataFrames and Parquet (the ``frames`` extra: pandas, pyarrow).

A frame is tidy: one row per case (or per point of a series), one column per quantity, each
column named by the table's header, which carries the unit (``cor [-]``, ``modulus_Pa``,
``strain [-]``), as in the CSV export.
"""

from __future__ import annotations

from typing import Any

EXTRA = "pip install 'gelsweep[frames]' (pandas, pyarrow)"


def table_frame(table: Any):
    """A ``Table`` (or its JSON: ``{"columns": [{name, unit, header}], "rows": [...]}``) as a DataFrame."""
    try:
        import pandas as pd
    except ImportError as e:  # an optional dependency: say which extra brings it
        raise ImportError(f"frames need pandas: {EXTRA}") from e
    if hasattr(table, "model_dump"):
        table = table.model_dump()
    columns = table["columns"]
    headers = [c["header"] for c in columns]
    if len(set(headers)) != len(headers):  # the tables keep names unique; a frame must never double one
        dup = sorted({h for h in headers if headers.count(h) > 1})
        raise ValueError(f"table {table.get('table')!r} has duplicated columns: {', '.join(dup)}")
    data = {h: [row.get(c["name"]) for row in table["rows"]] for h, c in zip(headers, columns)}
    frame = pd.DataFrame(data, columns=headers)
    # a metric that is NaN in JSON arrives as null: a numeric column with nulls holds NaN, not None
    for h in headers:
        values = [v for v in frame[h] if v is not None]
        if (
            frame[h].dtype == object
            and values
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
        ):
            frame[h] = pd.to_numeric(frame[h])
    return frame


def to_parquet(table: Any) -> bytes:
    """The table as Parquet bytes (pyarrow), columns as in :func:`table_frame`."""
    import io

    try:
        import pyarrow  # noqa: F401
    except ImportError as e:
        raise ImportError(f"Parquet needs pyarrow: {EXTRA}") from e
    buf = io.BytesIO()
    table_frame(table).to_parquet(buf, engine="pyarrow", index=False)
    return buf.getvalue()
