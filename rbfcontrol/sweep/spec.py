"""The sweep spec file (``rbfcontrol sweep SPEC.toml``): the base scenario, the controller, optionally a
duration and a noise seed, and exactly one of

- ``[grid]``: lists of values for dotted scenario keys (``"controller.gamma" = [0.4, 4, 40]``), their
  Cartesian product;
- ``[random]``: ``samples = N`` points drawn (``seed``) from ranges
  ``"controller.k" = { low = 100, high = 1000, scale = "log" }`` (``scale`` uniform or log, ``integer``
  for whole numbers);
- ``[search]``: an Optuna search of ``trials = N`` over ranges as in ``[random]``, ``minimize =
  "<metric of metrics.json>"``, optional ``constraints = { "<metric>" = max }``, ``sampler`` (``tpe``, the
  default, or ``random``) and ``seed``.

``[grid]`` and ``[random]`` may name ``minimize`` too: the metric by which the summary ranks the runs.
Dotted keys may be written quoted (``"controller.gamma" = ...``) or as TOML's nested keys
(``controller.gamma = ...``). Every key and value is checked before a run starts: unknown keys name the
nearest valid one, and each swept value is applied to the scenario and validated as a scenario file would
be (:func:`rbfcontrol.scenario.overrides.apply_overrides`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from .. import files
from .. import validate as v
from ..errors import SweepSpecError, suggest_key
from ..scenario.extends import scenario_names
from ..scenario.overrides import apply_overrides, scenario_keys
from ..scenario.scenario import Scenario
from ..scenario.schema import CONTROLLERS
from .columns import metric_names

_E = SweepSpecError
KINDS = ("grid", "random", "search")
SPEC_KEYS = ("scenario", "controller", "duration", "seed", *KINDS)
#: The keys of each table that are not swept scenario keys.
TABLE_KEYS = {"grid": ("minimize",), "random": ("samples", "seed", "minimize"),
              "search": ("trials", "seed", "minimize", "constraints", "sampler")}
RANGE_KEYS = ("low", "high", "scale", "integer")
SCALES = ("uniform", "log")
SAMPLERS = ("tpe", "random")
DEFAULT_METRIC = "rms_impedance_error_m"
#: At most this many runs in one sweep (a grid's product, samples, trials): a typo of a few zeros is refused.
MAX_RUNS = 100_000
#: Scenario keys the spec sets itself (``controller``, ``duration``, ``seed``): swept and set at once is refused.
_FIXED = {"controller": "controller.kind", "duration": "simulation.duration", "seed": "simulation.seed"}


@dataclass(frozen=True)
class Range:
    """A range of a ``[random]`` or ``[search]`` key: ``low`` to ``high`` (in the key's unit), drawn
    uniformly or log-uniformly, as whole numbers if ``integer``."""

    low: float
    high: float
    scale: str = "uniform"
    integer: bool = False


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep spec. ``count`` is the number of runs: the grid's product, the random samples or
    the search's trials. ``base`` is the scenario as loaded, without the spec's overrides."""

    path: Path
    scenario: str
    base: Scenario = field(repr=False)
    kind: str
    controller: str | None = None
    duration_s: float | None = None
    seed: int | None = None
    grid: Mapping[str, tuple[Any, ...]] = field(default_factory=dict)
    ranges: Mapping[str, Range] = field(default_factory=dict)
    count: int = 0
    sampler_seed: int = 0
    minimize: str = DEFAULT_METRIC
    constraints: Mapping[str, float] = field(default_factory=dict)
    sampler: str = "tpe"

    @property
    def keys(self) -> tuple[str, ...]:
        """The swept dotted scenario keys, in the spec's order."""
        return tuple(self.grid) if self.kind == "grid" else tuple(self.ranges)

    def fixed(self) -> dict[str, Any]:
        """The dotted overrides every run shares (the spec's controller, duration and seed)."""
        values = {"controller": self.controller, "duration": self.duration_s, "seed": self.seed}
        return {_FIXED[k]: val for k, val in values.items() if val is not None}

    def run_scenario(self, params: Mapping[str, Any], *, label: str = "") -> Scenario:
        """The scenario of one run: the base with the spec's overrides and the run's ``params``."""
        source = f"{self.path}: {label or self.kind}"
        return apply_overrides(self.base, {**self.fixed(), **params}, source=source)

    def with_size(self, *, duration_s: float | None = None, count: int | None = None) -> SweepSpec:
        """A copy with another duration [s] or number of samples/trials (not of a grid), validated."""
        out = self
        if duration_s is not None:
            out = replace(out, duration_s=v.real(duration_s, source="duration_s", key="", error=_E, minimum=0.0,
                                                 strict_minimum=True))
        if count is not None:
            if self.kind == "grid":
                raise _E("a grid's size is its lists of values", source="count")
            out = replace(out, count=_whole(count, 1, MAX_RUNS, "count", ""))
        check_values(out)
        return out


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep spec file (module docstring), its scenario and every swept value."""
    path = Path(path)
    data = files.read_toml(path, _E)
    s = str(path)
    v.check_keys(data, SPEC_KEYS, source=s, prefix="", error=_E, required=("scenario",))
    given = [k for k in KINDS if k in data]
    if len(given) != 1:
        found = f"got {', '.join(f'[{k}]' for k in given)}" if given else "found none"
        raise _E(f"give exactly one of [grid], [random], [search]; {found}", source=s)
    kind = given[0]
    table = data[kind]
    if not isinstance(table, Mapping):
        raise _E("must be a table", source=s, key=kind)
    ref = _scenario_ref(data["scenario"], path)
    spec = SweepSpec(path=path, scenario=ref, base=Scenario.load(ref), kind=kind, **_header(data, s),
                     **_table(table, kind, s))
    for key, dotted in _FIXED.items():
        if key in data and dotted in spec.keys:
            raise _E(f"is set here and swept as {dotted!r} in [{kind}]; give one of them", source=s, key=key)
    check_values(spec)
    return spec


def check_values(spec: SweepSpec) -> None:
    """Apply the spec's overrides, each grid value and each range's ends to the scenario: a value of the
    wrong type or out of range is refused as the scenario file would refuse it, naming the spec and key."""
    spec.run_scenario({}, label="")
    for key, values in spec.grid.items():
        for value in values:
            spec.run_scenario({key: value})
    for key, rng in spec.ranges.items():
        for end in (rng.low, rng.high):
            spec.run_scenario({key: int(end) if rng.integer else end})


def _scenario_ref(value: Any, path: Path) -> str:
    """A built-in scenario's name, or the path of a scenario file (relative to the spec's folder)."""
    if not isinstance(value, str) or not value:
        raise _E(f"must be a built-in scenario name or a scenario file, got {value!r}", source=str(path),
                 key="scenario")
    if value in scenario_names():
        return value
    file = files.resolved(path.parent / value)
    if files.kind(file) != "file":
        hint = suggest_key(value, scenario_names())
        raise _E(f"no built-in scenario or file {value!r}{hint} (a file is relative to the spec); built-in: "
                 f"{', '.join(scenario_names())}", source=str(path), key="scenario")
    return str(file)


def _header(data: Mapping[str, Any], s: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if "controller" in data:
        out["controller"] = v.choice(data["controller"], CONTROLLERS, source=s, key="controller", error=_E)
    if "duration" in data:
        out["duration_s"] = v.real(data["duration"], source=s, key="duration", error=_E, minimum=0.0,
                                   strict_minimum=True, unit="s")
    if "seed" in data:
        out["seed"] = _whole(data["seed"], 0, 2**63 - 1, s, "seed")
    return out


def _table(table: Mapping[str, Any], kind: str, s: str) -> dict[str, Any]:
    params = _params(table, kind, s)
    out: dict[str, Any] = {"minimize": _metric(table.get("minimize", DEFAULT_METRIC), s, f"{kind}.minimize")}
    if kind == "grid":
        out["grid"] = {key: _values(val, s, f"grid.{key}") for key, val in params.items()}
        out["count"] = math.prod(len(vals) for vals in out["grid"].values())
        if out["count"] > MAX_RUNS:
            raise _E(f"the grid has {out['count']:,} points; at most {MAX_RUNS:,}", source=s, key="grid")
        return out
    count_key = "samples" if kind == "random" else "trials"
    if count_key not in table:
        raise _E("required key is missing", source=s, key=f"{kind}.{count_key}")
    out["count"] = _whole(table[count_key], 1, MAX_RUNS, s, f"{kind}.{count_key}")
    out["sampler_seed"] = _whole(table.get("seed", 0), 0, 2**32 - 1, s, f"{kind}.seed")
    out["ranges"] = {key: _range(val, s, f"{kind}.{key}") for key, val in params.items()}
    if kind == "search":
        out["sampler"] = v.choice(table.get("sampler", "tpe"), SAMPLERS, source=s, key="search.sampler", error=_E)
        constraints = table.get("constraints", {})
        if not isinstance(constraints, Mapping):
            raise _E("must be a table of metric = maximum", source=s, key="search.constraints")
        out["constraints"] = {_metric(name, s, "search.constraints"):
                              v.real(bound, source=s, key=f"search.constraints.{name}", error=_E)
                              for name, bound in constraints.items()}
    return out


def _params(table: Mapping[str, Any], kind: str, s: str) -> dict[str, Any]:
    """The swept keys of a table, flattened to dotted names (``controller = { gamma = ... }`` is
    ``controller.gamma``), each checked against the scenario's keys."""
    found: dict[str, Any] = {}

    def walk(node: Mapping[str, Any], prefix: str) -> None:
        for key, value in node.items():
            if not prefix and key in TABLE_KEYS[kind]:
                continue
            is_range = kind != "grid" and isinstance(value, Mapping) and bool({"low", "high"} & set(value))
            if isinstance(value, Mapping) and not is_range:
                walk(value, f"{prefix}{key}.")
            else:
                found[f"{prefix}{key}"] = value

    walk(table, "")
    known = scenario_keys()
    for dotted in found:
        if dotted not in known:
            hint = suggest_key(dotted, [*TABLE_KEYS[kind], *known])
            raise _E(f"unknown key{hint}; [{kind}] takes {', '.join(TABLE_KEYS[kind])} and dotted scenario keys "
                     "(`rbfcontrol scenarios --keys`)", source=s, key=f"{kind}.{dotted}")
    if not found:
        raise _E("names no scenario key to sweep (e.g. \"controller.gamma\")", source=s, key=kind)
    return found


def _values(value: Any, s: str, key: str) -> tuple[Any, ...]:
    if not isinstance(value, list):
        raise _E(f"must be a list of values, got {value!r}", source=s, key=key)
    if not value:
        raise _E("is an empty list: give at least one value", source=s, key=key)
    seen: set[str] = set()
    for item in value:
        text = json.dumps(item, sort_keys=True, default=str)  # TOML dates and times: checked by their key later
        if text in seen:
            raise _E(f"holds {item!r} twice", source=s, key=key)
        seen.add(text)
    return tuple(value)


def _range(value: Any, s: str, key: str) -> Range:
    if not isinstance(value, Mapping):
        raise _E(f"must be a range {{ low = ..., high = ..., scale = \"uniform\" | \"log\" }}, got {value!r}",
                 source=s, key=key)
    v.check_keys(value, RANGE_KEYS, source=s, prefix=f"{key}.", error=_E, required=("low", "high"))
    low = v.real(value["low"], source=s, key=f"{key}.low", error=_E)
    high = v.real(value["high"], source=s, key=f"{key}.high", error=_E)
    if not low < high:
        raise _E(f"low must be below high, got {low:g} and {high:g}", source=s, key=key)
    scale = v.choice(value.get("scale", "uniform"), SCALES, source=s, key=f"{key}.scale", error=_E)
    if scale == "log" and low <= 0.0:
        raise _E(f"a log scale needs low > 0, got {low:g}", source=s, key=f"{key}.low")
    integer = value.get("integer", False)
    if not isinstance(integer, bool):
        raise _E(f"must be true or false, got {integer!r}", source=s, key=f"{key}.integer")
    if integer and not (low.is_integer() and high.is_integer()):
        raise _E(f"an integer range needs whole ends, got {low:g} and {high:g}", source=s, key=key)
    return Range(low=low, high=high, scale=scale, integer=integer)


def _metric(name: Any, s: str, key: str) -> str:
    names = metric_names()
    if not isinstance(name, str) or name not in names:
        hint = suggest_key(name, names) if isinstance(name, str) else ""
        raise _E(f"unknown metric {name!r}{hint}; metrics of metrics.json: {', '.join(names)}", source=s, key=key)
    return name


def _whole(value: Any, low: int, high: int, s: str, key: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise _E(f"must be a whole number from {low} to {high:,}, got {value!r}", source=s, key=key or None)
    return value
