"""The built-in scenario files (``rbfcontrol/scenario/scenarios/*.toml``) and ``extends``: a scenario
file that starts from another (a built-in name or a file) and changes some of its keys."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .. import files
from ..errors import ScenarioError, UnknownNameError
from .law_table import LAW_KEYS

SCENARIO_DIR = Path(__file__).with_name("scenarios")
ARM_KEYS = ("preset", "dh", "urdf", "example_robot_data")  # keys of [robot] that choose the arm
KIND_TABLES = ("trajectory", "environment")  # tables whose keys depend on their ``kind``


def scenario_names() -> list[str]:
    """Names of the built-in scenarios."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def scenario_summary(name: str) -> str:
    """The first line of a built-in scenario's header comment."""
    text = files.read_text(SCENARIO_DIR / f"{name}.toml", error=ScenarioError, max_bytes=files.MAX_TOML_BYTES)
    for line in text.splitlines():
        if line.startswith("#"):
            return line.lstrip("# ").strip()
    return ""


def scenario_path(name_or_path: str | Path) -> Path:
    """The file of a built-in scenario name, or the given path of a scenario file."""
    text = str(name_or_path)
    if text in scenario_names():
        return SCENARIO_DIR / f"{text}.toml"
    if text.endswith(".toml") or files.kind(text) is not None:
        return Path(text)
    raise UnknownNameError("scenario", text, scenario_names())


def resolve_extends(data: dict[str, Any], path: Path, *, seen: tuple[Path, ...]) -> dict[str, Any]:
    """``extends = "NAME"`` (a built-in) or ``"file.toml"`` (relative to this file): the base's tables,
    updated key by key with this file's; a ``[robot]`` table that chooses an arm (one of ``ARM_KEYS``)
    replaces the base's whole ``[robot]`` table (its IK seed and frames belong to the base's arm), and a
    ``[trajectory]`` or ``[environment]`` of another ``kind`` the base's table of that name, and another
    ``controller.law`` the base's gains of its own law."""
    base_name = data.pop("extends", None)
    if base_name is None:
        return data
    if not isinstance(base_name, str):
        raise ScenarioError(f"must be a scenario name or file, got {base_name!r}", source=str(path), key="extends")
    if base_name in scenario_names():
        base_path = SCENARIO_DIR / f"{base_name}.toml"
    elif base_name.endswith(".toml"):
        base_path = path.parent / base_name
    else:
        raise UnknownNameError("scenario", base_name, scenario_names(), source=f"{path}: extends")
    resolved = files.resolved(base_path)
    if resolved in seen:
        raise ScenarioError(f"extends itself through {base_name!r}", source=str(path), key="extends")
    base = resolve_extends(files.read_toml(base_path, ScenarioError), base_path, seen=(*seen, resolved))
    robot = base.get("robot")
    if isinstance(robot, dict):  # the base's files are relative to the base's folder, not to this file's
        for key in ("dh", "urdf"):
            if isinstance(robot.get(key), str):
                robot[key] = str(files.resolved(base_path.parent / robot[key]))
    over_robot = data.get("robot")
    if isinstance(over_robot, Mapping) and any(k in over_robot for k in ARM_KEYS):
        base.pop("robot", None)  # a key that chooses the arm replaces the base's whole [robot] table
    over_ctl, base_ctl = data.get("controller"), base.get("controller")
    if isinstance(over_ctl, Mapping) and isinstance(base_ctl, dict) and "law" in over_ctl \
            and over_ctl["law"] != base_ctl.get("law", "tracking"):  # another law: the base's law's own gains go
        for keys in LAW_KEYS.values():
            for key in keys:
                base_ctl.pop(key, None)
    for table in KIND_TABLES:  # so does another kind of reference or environment
        over, under = data.get(table), base.get(table)
        if isinstance(over, Mapping) and isinstance(under, Mapping) and over.get("kind", under.get("kind")) != \
                under.get("kind"):
            base.pop(table)
    return merge(base, data)


def merge(base: dict[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with ``over``'s keys set, tables merged key by key."""
    out = dict(base)
    for key, value in over.items():
        out[key] = merge(out[key], value) if isinstance(value, Mapping) and isinstance(out.get(key), dict) \
            else value
    return out
