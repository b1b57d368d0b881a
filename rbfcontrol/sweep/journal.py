"""The sweep's journal: one JSON line per finished run, appended (and flushed to disk) as the run finishes,
so that an interrupted sweep (Ctrl-C, a killed process, a lost machine) keeps every finished row. The
results tables are rebuilt from it (:mod:`.tables`), and ``--resume`` reads it to run only the missing runs.

A line cut short by a kill while it was written is dropped when the journal is read, and cut off before the
next row is appended.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from ..errors import InputError

JOURNAL = "journal.jsonl"


@dataclass
class Row:
    """One run's row: its id, parameters (dotted scenario key -> value), status (``ok``, ``stopped``,
    ``refused``, ``failed``: :data:`rbfcontrol.sweep.columns.STATUSES`), the error text, the metrics of its
    ``metrics.json`` (those of the log so far for a stopped run; none for a refused or failed one), the wall
    time of the run [s], in a search whether it met the constraints, and the path it took (``engine``:
    ``path``, ``key`` of :meth:`rbfcontrol.sim.engine.declaration.Engine.meta` and ``batch_size``, the episodes of its
    batch, 1 alone; empty for a run that did not step)."""

    run_id: int
    params: dict[str, Any]
    status: str
    error: str = ""
    metrics: dict[str, Any] = field(default_factory=dict)
    wall_time_s: float = 0.0
    feasible: bool | None = None
    engine: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> str:
        return json.dumps(_finite(asdict(self)), sort_keys=True, allow_nan=False)

    @classmethod
    def from_json(cls, text: str) -> Row:
        data = json.loads(text)
        return cls(**{k: data[k] for k in data if k in cls.__dataclass_fields__})


class Journal:
    """The append-only journal file ``out/journal.jsonl``."""

    def __init__(self, out_dir: Path) -> None:
        self.path = Path(out_dir) / JOURNAL

    def rows(self) -> list[Row]:
        """The finished rows, in the order they finished (a partial last line is dropped)."""
        if not self.path.exists():
            return []
        rows = []
        try:
            lines = self.path.read_text(encoding="utf-8").split("\n")
        except OSError as err:
            raise InputError(f"cannot read ({err.strerror})", source=str(self.path)) from err
        for number, line in enumerate(lines, start=1):
            if not line.strip():
                continue
            try:
                rows.append(Row.from_json(line))
            except (ValueError, TypeError) as err:
                if number == len(lines):  # written when the sweep was killed: that run is rerun
                    break
                raise InputError(f"line {number} is not a row ({err})", source=str(self.path)) from err
        return rows

    def append(self, row: Row) -> None:
        """Append a row and flush it to disk before returning."""
        self._cut_partial_line()
        with self.path.open("a", encoding="utf-8") as fh:
            fh.write(row.to_json() + "\n")
            fh.flush()
            os.fsync(fh.fileno())

    def _cut_partial_line(self) -> None:
        if not self.path.exists() or self.path.stat().st_size == 0:
            return
        with self.path.open("rb+") as fh:
            fh.seek(-1, os.SEEK_END)
            if fh.read(1) == b"\n":
                return
            fh.seek(0)
            data = fh.read()
            fh.truncate(data.rfind(b"\n") + 1)


def _finite(value: Any) -> Any:
    """NaN and infinities as null (JSON has neither)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(val) for k, val in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(val) for val in value]
    return value
