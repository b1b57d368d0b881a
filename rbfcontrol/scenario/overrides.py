"""Dotted-key overrides of a scenario: ``{"controller.gamma": 4.0, "controller.rbf.nodes": 20}`` set keys of
the scenario file's tables, and the result is validated as a whole scenario file would be.

A dotted key is ``<table>.<key>`` of :data:`rbfcontrol.scenario.schema.SCHEMA` (``controller.rbf.nodes``
names the key ``nodes`` of the table ``[controller.rbf]``); :func:`scenario_keys` lists them. The overrides
are merged into the scenario's raw tables (``Scenario.raw``, ``extends`` already resolved) and the merged
tables go through :meth:`Scenario.from_dict` again, so a value of the wrong type or out of range is refused
exactly as in a file, naming the key. Relative file paths (``robot.dh``, ``robot.urdf``) stay relative to
the scenario's own file (the folder of ``Scenario.source``).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

from ..errors import ScenarioError, bracket_unit, suggest_key
from . import schema
from .scenario import Scenario


def scenario_keys() -> list[str]:
    """Every dotted key a scenario file accepts (``robot.preset`` ... ``controller.rbf.nodes`` ...)."""
    keys = []
    for table, entries in schema.SCHEMA.items():
        keys += [f"{table}.{key}" for key in entries if f"{table}.{key}" not in schema.SCHEMA]
    return keys


def key_unit(dotted: str) -> str:
    """The unit of a dotted key from its schema text (``"kg s²/m²"`` for ``controller.gamma``), or ``""``."""
    table, _, key = dotted.rpartition(".")
    return bracket_unit(schema.SCHEMA.get(table, {}).get(key, ""))


def check_key(dotted: Any, *, source: str, prefix: str = "") -> str:
    """``dotted`` if it is a scenario key, else a :class:`ScenarioError` naming the nearest valid one."""
    keys = scenario_keys()
    if not isinstance(dotted, str) or dotted not in keys:
        hint = suggest_key(dotted, keys, {k: key_unit(k) for k in keys}) if isinstance(dotted, str) else ""
        raise ScenarioError(f"unknown scenario key{hint}; `rbfcontrol scenarios --keys` lists them", source=source,
                            key=f"{prefix}{dotted}")
    return dotted


def apply_overrides(scenario: Scenario, values: Mapping[str, Any], *, source: str | None = None) -> Scenario:
    """``scenario`` with the dotted keys of ``values`` set, validated as a scenario file.

    Args:
        scenario: a validated scenario (its ``raw`` tables are the starting point).
        values: dotted key -> value, e.g. ``{"controller.gamma": 4.0, "simulation.duration": 0.5}``.
        source: names the overrides in error messages (e.g. ``"sweep.toml: grid"``); default: the scenario's
            source.

    Raises:
        ScenarioError: an unknown key (the nearest valid one named) or a value the schema refuses.
    """
    label = source or scenario.source
    data = copy.deepcopy(dict(scenario.raw))
    for dotted, value in values.items():
        check_key(dotted, source=label)
        table, _, key = dotted.rpartition(".")
        node = data
        for part in table.split("."):
            sub = node.setdefault(part, {})
            if not isinstance(sub, dict):
                raise ScenarioError("must be a table", source=scenario.source, key=part)
            node = sub
        node[key] = copy.deepcopy(value)
    origin = Path(scenario.source)
    base_dir = origin.parent if origin.is_file() else None
    new = Scenario.from_dict(data, name=scenario.name, source=label, base_dir=base_dir)
    return replace(new, source=scenario.source)
