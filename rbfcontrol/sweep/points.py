"""The points of a sweep: a grid's Cartesian product or a seeded random sample of ranges, each a mapping of
dotted scenario key to value, and the key that identifies a run by its parameter values (for ``--resume``).
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from .spec import Range, SweepSpec

Point = dict[str, Any]


def grid_points(grid: Mapping[str, tuple[Any, ...]]) -> list[Point]:
    """The Cartesian product of the grid's lists, the last key varying fastest."""
    keys = list(grid)
    return [dict(zip(keys, values, strict=True)) for values in itertools.product(*(grid[k] for k in keys))]


def random_points(ranges: Mapping[str, Range], count: int, seed: int) -> list[Point]:
    """``count`` points drawn with ``numpy.random.default_rng(seed)``, one point after the other and the keys
    in order, so that the first N points of a larger sample are the N points of a smaller one (a sweep
    resumed with more samples reruns none of the old ones)."""
    rng = np.random.default_rng(seed)
    return [{key: draw(rng, r) for key, r in ranges.items()} for _ in range(count)]


def draw(rng: np.random.Generator, r: Range) -> float | int:
    """One value of the range: uniform in [low, high] or log-uniform (uniform in log). An integer range
    draws from [low, high + 1) and floors, so that every whole number from low to high is as likely (on the
    log scale: as likely as the width of its interval in log)."""
    u = float(rng.random())
    high = r.high + 1.0 if r.integer else r.high
    if r.scale == "log":
        value = math.exp(math.log(r.low) + u * (math.log(high) - math.log(r.low)))
    else:
        value = r.low + u * (high - r.low)
    return int(min(math.floor(value), r.high)) if r.integer else value


def sweep_points(spec: SweepSpec) -> list[Point]:
    """The points of a grid or random sweep (a search asks its sampler instead: :mod:`.search`)."""
    if spec.kind == "grid":
        return grid_points(spec.grid)
    if spec.kind == "random":
        return random_points(spec.ranges, spec.count, spec.sampler_seed)
    raise ValueError(f"a {spec.kind} has no fixed points")


def run_key(params: Mapping[str, Any]) -> str:
    """The identity of a run: its parameter values as canonical JSON (keys sorted)."""
    return json.dumps(dict(params), sort_keys=True, separators=(",", ":"))
