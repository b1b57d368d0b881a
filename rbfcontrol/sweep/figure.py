"""``summary.png``: the spec's metric against each swept key (one panel per key, the best run starred, runs
that did not complete as crosses along the top), for a grid of two keys the metric as a heat map over the grid
(a colour bar with the metric's unit; a cell without the metric blank), and for a search its history (the metric
per trial, the best so far, the best trial starred). Axes with units; a key's axis is logarithmic when its range
is sampled in log or its values span more than a factor of 10 at a constant ratio (:func:`log_axis`), the
metric's when its values span more than a decade."""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .columns import header
from .journal import Row
from .progress import failed
from .spec import SweepSpec
from .summary import ranked
from .tables import latest

FIGURE = "summary.png"
DECADES_FOR_LOG = 1.0  # a positive axis whose values span more than this many decades is drawn in log
RATIO_RTOL = 1e-6  # [-] consecutive ratios of a key's values this close are one constant ratio (a geometric grid)
MINOR_LABELS_DECADES = 2.0  # a log axis of at most this many decades is labelled at 2 and 5 × 10^k too
PANEL_W_IN, PANEL_H_IN, COLUMNS = 4.2, 3.4, 3
OK_COLOR, BAD_COLOR, BEST_COLOR, INFEASIBLE_COLOR = "tab:blue", "0.55", "tab:red", "tab:orange"


def write_figure(spec: SweepSpec, rows: Sequence[Row], out: Path) -> Path | None:
    """Draw and save ``out/summary.png``; None when no run has the metric (nothing to draw)."""
    rows = latest(rows)
    metric = spec.minimize
    good = ranked(rows, metric)
    if not good:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    heat = spec.kind == "grid" and len(spec.keys) == 2
    panels = len(spec.keys) + (spec.kind == "search") + heat
    cols = min(COLUMNS, panels)
    lines = math.ceil(panels / cols)
    fig, axes = plt.subplots(lines, cols, figsize=(PANEL_W_IN * cols, PANEL_H_IN * lines), squeeze=False)
    flat = list(axes.flat)
    best = good[0]
    infeasible = [r for r in rows if r.status == "ok" and r.feasible is False and _number(r.metrics.get(metric))]
    bad = [r for r in rows if failed(r) and r not in infeasible]
    for i, (ax, key) in enumerate(zip(flat, spec.keys, strict=False)):
        _scatter(ax, key, metric, good, infeasible, bad, best, log_x=_log_x(spec, key, rows), legend=i == 0)
    if spec.kind == "search":
        _history(flat[len(spec.keys)], metric, rows, good, infeasible, bad, best)
    if heat:
        _heat_map(fig, flat[len(spec.keys)], spec, metric, good, best)
    for ax in flat[panels:]:
        ax.set_visible(False)
    fig.suptitle(f"{spec.path.name}: {header(metric)}, {len(good)} of {len(rows)} runs "
                 f"{'feasible' if spec.constraints else 'ok'}; best: {'trial' if spec.kind == 'search' else 'run'} "
                 f"{best.run_id}", fontsize=11)
    fig.tight_layout()
    path = out / FIGURE
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _scatter(ax: Any, key: str, metric: str, good: list[Row], infeasible: list[Row], bad: list[Row], best: Row,
             *, log_x: bool, legend: bool) -> None:
    numeric = [r for r in good if _number(r.params.get(key))]
    ax.scatter([r.params[key] for r in numeric], [r.metrics[metric] for r in numeric], s=18, color=OK_COLOR,
               label="ok", zorder=2)
    pts = [r for r in infeasible if _number(r.params.get(key))]
    if pts:
        ax.scatter([r.params[key] for r in pts], [r.metrics[metric] for r in pts], s=18, color=INFEASIBLE_COLOR,
                   label="breaks a constraint", zorder=2)
    if _number(best.params.get(key)):
        ax.scatter([best.params[key]], [best.metrics[metric]], s=160, marker="*", color=BEST_COLOR,
                   label=f"best (run {best.run_id})", zorder=3)
    if log_x:
        _log_axis(ax.xaxis, ax.set_xscale)
    _log_y(ax, [r.metrics[metric] for r in good + infeasible])
    _crosses(ax, [r.params.get(key) for r in bad if _number(r.params.get(key))])
    ax.set_xlabel(header(key))
    ax.set_ylabel(header(metric))
    ax.grid(True, which="both", alpha=0.3)
    if legend:
        ax.legend(fontsize=7, loc="best", framealpha=0.8)


def _history(ax: Any, metric: str, rows: list[Row], good: list[Row], infeasible: list[Row], bad: list[Row],
             best: Row) -> None:
    ax.scatter([r.run_id for r in good], [r.metrics[metric] for r in good], s=14, color=OK_COLOR, label="trial")
    if infeasible:
        ax.scatter([r.run_id for r in infeasible], [r.metrics[metric] for r in infeasible], s=14,
                   color=INFEASIBLE_COLOR, label="breaks a constraint")
    so_far, xs, ys = math.inf, [], []
    for r in rows:
        if r in good:
            so_far = min(so_far, float(r.metrics[metric]))
        if math.isfinite(so_far):
            xs.append(r.run_id)
            ys.append(so_far)
    ax.step([*xs, xs[-1] + 0.5], [*ys, ys[-1]], where="post", color=BEST_COLOR, lw=1.2, label="best so far")
    ax.scatter([best.run_id], [best.metrics[metric]], s=160, marker="*", color=BEST_COLOR,
               label=f"best (trial {best.run_id})", zorder=3)
    _log_y(ax, [r.metrics[metric] for r in good + infeasible])
    _crosses(ax, [r.run_id for r in bad])
    ax.set_xlabel("trial")
    ax.set_ylabel(header(metric))
    ax.set_title("search history", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="best", framealpha=0.8)


def _crosses(ax: Any, xs: list[Any]) -> None:
    """Runs that did not complete: crosses along the top edge (they have no metric to plot)."""
    if xs:
        low, high = ax.get_ylim()
        ax.scatter(xs, [high] * len(xs), marker="x", color=BAD_COLOR, label="did not complete", zorder=2,
                   clip_on=False)
        ax.set_ylim(low, high)


def _log_axis(axis: Any, set_scale: Any) -> None:
    """A log axis labelled in plain numbers: at 1, 2, 5 × 10^k when it spans two decades or fewer, else at the
    powers of ten only."""
    from matplotlib.ticker import FuncFormatter, LogLocator

    def minor(value: float, _pos: int) -> str:  # asked when drawn, with the axis' final limits
        low, high = sorted(axis.get_view_interval())
        return f"{value:g}" if low > 0 and math.log10(high / low) <= MINOR_LABELS_DECADES else ""

    set_scale("log")
    axis.set_major_formatter(FuncFormatter(lambda value, _pos: f"{value:g}"))
    axis.set_minor_locator(LogLocator(subs=(2.0, 5.0)))
    axis.set_minor_formatter(FuncFormatter(minor))


def grid_cells(spec: SweepSpec, metric: str, good: Sequence[Row]) -> tuple[list[Any], list[Any], Any]:
    """A grid of two keys as the heat map's cells: the first key's values (sorted, when numbers), the second's, and
    the metric (len(second) × len(first); NaN where no completed run has it)."""
    import numpy as np

    xs, ys = ([*sorted(vals)] if all(_number(v) for v in vals) else list(vals)
              for vals in (spec.grid[key] for key in spec.keys))
    kx, ky = spec.keys
    cells = np.full((len(ys), len(xs)), np.nan)
    for r in good:
        if r.params.get(kx) in xs and r.params.get(ky) in ys:
            cells[ys.index(r.params[ky]), xs.index(r.params[kx])] = float(r.metrics[metric])
    return xs, ys, cells


def _heat_map(fig: Any, ax: Any, spec: SweepSpec, metric: str, good: list[Row], best: Row) -> None:
    """The metric over a grid of two keys (:func:`grid_cells`): one cell per pair of values, evenly spaced and
    labelled with the values, blank where no run has the metric; a colour bar with the metric's unit."""
    import numpy as np

    xs, ys, cells = grid_cells(spec, metric, good)
    kx, ky = spec.keys
    values = cells[np.isfinite(cells)]
    norm = None
    if _spans_decades(values.tolist()):
        from matplotlib.colors import LogNorm

        norm = LogNorm(vmin=float(values.min()), vmax=float(values.max()))
    image = ax.imshow(np.ma.masked_invalid(cells), origin="lower", aspect="auto", cmap="viridis", norm=norm)
    if best.params.get(kx) in xs and best.params.get(ky) in ys:
        ax.scatter([xs.index(best.params[kx])], [ys.index(best.params[ky])], s=160, marker="*", color=BEST_COLOR,
                   label=f"best (run {best.run_id})")
        ax.legend(fontsize=7, loc="best", framealpha=0.8)
    ax.set_xticks(range(len(xs)), [f"{v:g}" if _number(v) else str(v) for v in xs])
    ax.set_yticks(range(len(ys)), [f"{v:g}" if _number(v) else str(v) for v in ys])
    ax.set_xlabel(header(kx))
    ax.set_ylabel(header(ky))
    ax.set_title(f"{metric} over the grid", fontsize=10)
    fig.colorbar(image, ax=ax, label=header(metric))


def log_axis(values: Sequence[Any]) -> bool:
    """Whether a swept key's axis is logarithmic: its distinct values (numbers) are positive, span more than a
    factor of 10, and follow one another at a constant ratio (within :data:`RATIO_RTOL`: a geometric grid such
    as 1, 10, 100 or 0.4, 4, 40, 400); evenly spaced or irregular values keep a linear axis."""
    numbers = sorted({float(v) for v in values if _number(v)})
    if len(numbers) < 2 or numbers[0] <= 0 or numbers[-1] / numbers[0] <= 10.0:
        return False
    ratios = [b / a for a, b in itertools.pairwise(numbers)]
    return all(abs(r - ratios[0]) <= RATIO_RTOL * ratios[0] for r in ratios)


def _log_x(spec: SweepSpec, key: str, rows: list[Row]) -> bool:
    if key in spec.ranges:
        return spec.ranges[key].scale == "log"
    return log_axis(spec.grid[key] if key in spec.grid else [r.params.get(key) for r in rows])


def _log_y(ax: Any, values: list[Any]) -> None:
    if _spans_decades(values):
        _log_axis(ax.yaxis, ax.set_yscale)


def _spans_decades(values: list[Any]) -> bool:
    numbers = [float(v) for v in values if _number(v)]
    return bool(numbers) and min(numbers) > 0 and math.log10(max(numbers) / min(numbers)) > DECADES_FOR_LOG


def _number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
