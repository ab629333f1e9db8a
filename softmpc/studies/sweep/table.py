"""The study's table: one row per point, sorted by index, as CSV and Parquet.

Columns: ``index``, ``controller``, (``sample``), the swept and drawn parameters,
``status``, ``error``, ``warning``, then the metrics in the order the rows hold them.
"""

from __future__ import annotations

import csv
from collections.abc import Mapping, Sequence
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING, Any

from softmpc._atomic import staged_file
from softmpc.studies.sweep.dependencies import require
from softmpc.studies.sweep.parameters import PARAMETERS

if TYPE_CHECKING:
    from softmpc.studies.sweep.study import Study

__all__ = ["columns", "write_table"]

_TEXT_COLUMNS = ("controller", "status", "error", "warning")
_INTEGER_COLUMNS = ("index", "sample")


def columns(study: Study, rows: Sequence[Mapping[str, Any]]) -> tuple[list[str], list[str]]:
    """(every column in order, the metric columns)."""
    head = ["index", "controller"] + (["sample"] if study.samples else [])
    head += [*study.parameter_names, "status", "error", "warning"]
    metrics: list[str] = []
    for row in rows:
        for key in row:
            if key not in head and key not in metrics:
                metrics.append(key)
    return head + metrics, metrics


def write_table(
    study: Study, rows: Sequence[Mapping[str, Any]], out_dir: str | PathLike[str]
) -> dict[str, Path]:
    """Write the table as ``table.csv`` (floats in full precision) and ``table.parquet``.

    Returns:
        ``{"table_csv": path, "table_parquet": path}``.

    Raises:
        MissingDependencyError: pyarrow is not installed.
    """
    pa = require("pyarrow", "the sweep's Parquet table")
    pq = require("pyarrow.parquet", "the sweep's Parquet table")
    out = Path(out_dir)
    names, _ = columns(study, rows)
    csv_path, pq_path = out / "table.csv", out / "table.parquet"
    with staged_file(csv_path) as tmp, tmp.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(names)
        for row in rows:
            writer.writerow([_csv_cell(row.get(c)) for c in names])
    schema = pa.schema([(c, _arrow_type(pa, c)) for c in names])
    table = pa.Table.from_pylist([{c: row.get(c) for c in names} for row in rows], schema=schema)
    with staged_file(pq_path) as tmp:
        pq.write_table(table, tmp)
    return {"table_csv": csv_path, "table_parquet": pq_path}


def _arrow_type(pa: Any, column: str) -> Any:
    """int64 for indices, strings for text and named parameters, float64 for the rest."""
    if column in _INTEGER_COLUMNS:
        return pa.int64()
    param = PARAMETERS.get(column)
    if column in _TEXT_COLUMNS or (param is not None and not param.numeric):
        return pa.string()
    return pa.float64()


def _csv_cell(value: Any) -> Any:
    """Empty for a missing metric; floats in full precision (repr round-trips exactly)."""
    if value is None:
        return ""
    return repr(value) if isinstance(value, float) else value
