"""A scenario's tables as TOML text: what a run folder's ``scenario.toml`` holds (the inverse of ``tomllib``).

Only what a scenario file holds is written: strings, booleans, whole and real numbers (``repr``, which
``tomllib`` reads back to the same double, bit for bit), lists of those, lists of lists, and tables
(nested ones as ``[a.b]``; a table inside a list as an inline table). Keys that are not bare TOML keys are
quoted.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from typing import Any

from ..errors import ScenarioError

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def dumps(data: Mapping[str, Any]) -> str:
    """``data`` (tables of a scenario file) as TOML text."""
    lines: list[str] = []
    _table(data, (), lines)
    return "\n".join(lines).lstrip("\n") + "\n"


def _key(key: str) -> str:
    return key if _BARE_KEY.match(key) else json.dumps(key, ensure_ascii=False)


def _table(data: Mapping[str, Any], path: tuple[str, ...], lines: list[str]) -> None:
    scalars = {k: v for k, v in data.items() if not isinstance(v, Mapping)}
    tables = {k: v for k, v in data.items() if isinstance(v, Mapping)}
    if path and (scalars or not tables):
        lines += ["", f"[{'.'.join(_key(p) for p in path)}]"]
    lines += [f"{_key(k)} = {value(v, '.'.join((*path, k)))}" for k, v in scalars.items()]
    for key, sub in tables.items():
        _table(sub, (*path, key), lines)


def value(item: Any, key: str = "") -> str:
    """One TOML value: a string, boolean, number, list or inline table."""
    if isinstance(item, bool):
        return "true" if item else "false"
    if isinstance(item, str):
        return json.dumps(item, ensure_ascii=False)  # a TOML basic string: JSON's escapes are TOML's
    if isinstance(item, int):
        return str(item)
    if isinstance(item, float):
        if not math.isfinite(item):
            raise ScenarioError(f"cannot write the non-finite number {item!r}", key=key or None)
        return repr(item)
    if isinstance(item, Mapping):
        return "{ " + ", ".join(f"{_key(k)} = {value(v, f'{key}.{k}')}" for k, v in item.items()) + " }"
    if isinstance(item, list | tuple):
        return "[" + ", ".join(value(v, key) for v in item) + "]"
    if hasattr(item, "tolist"):  # a numpy array or number
        return value(item.tolist(), key)
    raise ScenarioError(f"cannot write a {type(item).__name__} as TOML", key=key or None)
