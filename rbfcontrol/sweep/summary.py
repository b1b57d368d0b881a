"""``summary.md``: what the sweep was (its spec), how its runs ended (counts by status), the best runs by the
spec's metric with their parameters, and the runs that did not complete with their errors. Every column
header carries its unit."""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .columns import STATUSES, header, metric_unit
from .journal import Row
from .progress import failed
from .spec import SweepSpec
from .tables import latest

SUMMARY = "summary.md"
BEST_SHOWN = 10
NOT_OK_SHOWN = 10
#: Metrics shown beside the ranked one in the table of best runs.
SHOWN_METRICS = ("rms_impedance_error_m", "rms_impedance_error_last_2s_m", "peak_force_N")


def ranked(rows: Sequence[Row], metric: str) -> list[Row]:
    """The runs that completed (and met the constraints) with a finite ``metric``, best (lowest) first."""
    good = [r for r in rows if not failed(r) and _is_number(r.metrics.get(metric))]
    return sorted(good, key=lambda r: (float(r.metrics[metric]), r.run_id))


def describe(spec: SweepSpec) -> str:
    """One sentence: what the sweep runs."""
    what = {"grid": f"a grid of {spec.count} runs", "random": f"{spec.count} random samples",
            "search": f"a search of {spec.count} trials ({spec.sampler.upper()} sampler, minimising "
                      f"`{spec.minimize}`)"}[spec.kind]
    controller = spec.controller or spec.base.controller
    duration = spec.duration_s if spec.duration_s is not None else spec.base.duration_s
    return (f"{what[0].upper()}{what[1:]} of scenario `{spec.scenario}` (controller "
            f"{controller}, {duration:g} s each) over {', '.join(f'`{k}`' for k in spec.keys)}.")


def summary_text(spec: SweepSpec, rows: Sequence[Row]) -> str:
    rows = latest(rows)
    keys = list(spec.keys)
    lines = [f"# Sweep `{spec.path.name}`", "", describe(spec), ""]
    counts = Counter(r.status for r in rows)
    infeasible = sum(1 for r in rows if r.status == "ok" and r.feasible is False)
    cells = [str(len(rows)), *(str(counts.get(s, 0)) for s in STATUSES)]
    head = ["runs", *STATUSES]
    if spec.kind == "search":
        head.append("ok but breaking a constraint")
        cells.append(str(infeasible))
    head.append("wall time of the runs [s]")
    cells.append(f"{sum(r.wall_time_s for r in rows):.1f}")
    lines += [*_table(head, [cells]), ""]
    best = ranked(rows, spec.minimize)
    shown = [spec.minimize, *(m for m in (*spec.constraints, *SHOWN_METRICS) if m != spec.minimize)]
    shown = list(dict.fromkeys(shown))
    lines += [f"## Best runs by `{spec.minimize}` [{metric_unit(spec.minimize)}]", ""]
    if best:
        body = [[str(i), str(r.run_id), *(_fmt(r.params.get(k)) for k in keys),
                 *(_fmt(r.metrics.get(m)) for m in shown), f"{r.wall_time_s:.2f}"]
                for i, r in enumerate(best[:BEST_SHOWN], start=1)]
        lines += _table(["rank", "run", *map(header, keys), *map(header, shown), header("wall_time_s")], body)
    else:
        lines.append("No run completed" + (" within the constraints." if spec.constraints else "."))
    not_ok = [r for r in rows if failed(r)]
    if not_ok:
        lines += ["", f"## Runs that did not complete{' or broke a constraint' if spec.constraints else ''} "
                  f"({len(not_ok)}{f', the first {NOT_OK_SHOWN}' if len(not_ok) > NOT_OK_SHOWN else ''})", ""]
        lines += _table(["run", *map(header, keys), "status", "error"],
                        [[str(r.run_id), *(_fmt(r.params.get(k)) for k in keys), r.status, _cell(r.error)]
                         for r in not_ok[:NOT_OK_SHOWN]])
    lines += ["", "## Spec", "", *_table(["key", "value"], _spec_rows(spec))]
    lines += ["", "Every run's row: `results.csv`, `results.parquet`; the figure: `summary.png`.", ""]
    return "\n".join(lines)


def write_summary(spec: SweepSpec, rows: Sequence[Row], out: Path) -> Path:
    path = out / SUMMARY
    path.write_text(summary_text(spec, rows), encoding="utf-8")
    return path


def _spec_rows(spec: SweepSpec) -> list[list[str]]:
    rows = [["scenario", f"`{spec.scenario}`"]]
    for key, value in (("controller", spec.controller), ("duration [s]", spec.duration_s), ("seed", spec.seed)):
        if value is not None:
            rows.append([key, _fmt(value)])
    for key, values in spec.grid.items():
        rows.append([f"grid: {header(key)}", ", ".join(_fmt(v) for v in values)])
    for key, r in spec.ranges.items():
        kind = "whole numbers, " if r.integer else ""
        rows.append([f"{spec.kind}: {header(key)}", f"{_fmt(r.low)} to {_fmt(r.high)} ({kind}{r.scale})"])
    if spec.kind != "grid":
        rows.append(["samples" if spec.kind == "random" else "trials", str(spec.count)])
        rows.append(["seed of the sampler", str(spec.sampler_seed)])
    rows.append(["minimize", f"`{spec.minimize}`"])
    for name, bound in spec.constraints.items():
        rows.append([f"constraint: {header(name)}", f"<= {bound:g}"])
    return rows


def _table(head: list[str], body: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head), *("| " + " | ".join(r) + " |" for r in body)]


def _fmt(value: Any) -> str:
    if value is None:
        return "—"
    if isinstance(value, float):
        return f"{value:.4g}" if math.isfinite(value) else str(value)
    if isinstance(value, list):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    return str(value)


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
