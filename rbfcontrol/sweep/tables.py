"""The results tables ``results.parquet`` and ``results.csv``, rebuilt from the journal's rows: one row per
run, the columns ``run_id``, every swept key (dotted, as in the spec), every metric of ``metrics.json``,
``status``, ``error``, ``wall_time_s``, the path the run took (``engine_path``, ``engine_key``, ``batch_size``)
and, for a search, ``feasible`` (:mod:`rbfcontrol.sweep.columns`). Missing values (a refused run's metrics) are
empty; a parameter whose value is a list (``trajectory.center``) is a list column in Parquet and JSON text in the CSV.
"""

from __future__ import annotations

import csv
import json
import math
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from .columns import BATCH_SIZE, ENGINE_KEY, ENGINE_PATH, ERROR, FEASIBLE, RUN_ID, STATUS, WALL, metric_names
from .journal import Row

PARQUET, CSV = "results.parquet", "results.csv"


def latest(rows: Iterable[Row]) -> list[Row]:
    """One row per run id (the last one written), sorted by run id."""
    by_id = {row.run_id: row for row in rows}
    return [by_id[k] for k in sorted(by_id)]


def columns(rows: Sequence[Row], keys: Sequence[str]) -> dict[str, list[Any]]:
    """The table's columns, in order (module docstring)."""
    found = {name for row in rows for name in row.metrics}
    metrics = [m for m in metric_names() if m in found] + sorted(found - set(metric_names()))
    table: dict[str, list[Any]] = {RUN_ID: [row.run_id for row in rows]}
    for key in keys:
        table[key] = _numbers([row.params.get(key) for row in rows])
    for name in metrics:
        table[name] = _numbers([_finite(row.metrics.get(name)) for row in rows])
    table[STATUS] = [row.status for row in rows]
    table[ERROR] = [row.error for row in rows]
    table[WALL] = [row.wall_time_s for row in rows]
    table[ENGINE_PATH] = [str(row.engine.get("path") or "") for row in rows]
    table[ENGINE_KEY] = [str(row.engine.get("key") or "") for row in rows]
    table[BATCH_SIZE] = _numbers([row.engine.get("batch_size") for row in rows])
    if any(row.feasible is not None for row in rows):
        table[FEASIBLE] = [row.feasible for row in rows]
    return table


def write_tables(rows: Sequence[Row], keys: Sequence[str], out: Path) -> list[Path]:
    """Write ``results.csv`` and ``results.parquet`` into ``out``; returns the paths written (the CSV alone,
    with a warning, when pyarrow is missing)."""
    table = columns(latest(rows), keys)
    paths = [_write_csv(table, out / CSV)]
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as err:
        print(f"rbfcontrol: warning: {PARQUET} not written: pyarrow is missing ({err}); "
              "pip install 'rbfcontrol[sweep]'", file=sys.stderr)
        return paths
    arrays = {}
    for name, values in table.items():
        try:
            arrays[name] = pa.array(values)
        except (pa.ArrowInvalid, pa.ArrowTypeError):  # mixed types (e.g. substeps = [2, "auto"]): as text
            arrays[name] = pa.array([None if v is None else v if isinstance(v, str) else json.dumps(v)
                                     for v in values])
    pq.write_table(pa.table(arrays), out / PARQUET)
    return [*paths, out / PARQUET]


def _write_csv(table: dict[str, list[Any]], path: Path) -> Path:
    with path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(table)
        for values in zip(*table.values(), strict=True):
            writer.writerow(["" if v is None else json.dumps(v) if isinstance(v, list | dict) else
                             repr(v) if isinstance(v, float) else v for v in values])
    return path


def _numbers(values: list[Any]) -> list[Any]:
    """Whole numbers as floats in a column that also holds fractions (one column type for Parquet)."""
    numeric = [v for v in values if v is not None]
    if numeric and all(isinstance(v, int | float) and not isinstance(v, bool) for v in numeric) \
            and any(isinstance(v, float) for v in numeric):
        return [None if v is None else float(v) for v in values]
    return values


def _finite(value: Any) -> Any:
    return None if isinstance(value, float) and not math.isfinite(value) else value
