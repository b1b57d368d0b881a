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


#: Words after which a full stop does not end a sentence.
_ABBREVIATIONS = ("e.g", "i.e", "Sect", "Fig", "Figs", "eq", "eqs", "cf", "vs", "al", "approx")


def scenario_summary(name: str) -> str:
    """The first sentence of a built-in scenario's header comment (which may run over several lines)."""
    words: list[str] = []
    header = files.read_text(SCENARIO_DIR / f"{name}.toml", error=ScenarioError, max_bytes=files.MAX_TOML_BYTES)
    for line in header.splitlines():
        text = line[1:].strip() if line.startswith("#") else None
        if not text or text.startswith("-") or (words and text.endswith(":") and " " not in text):
            break  # the end of the header's first paragraph
        for word in text.split():
            words.append(word)
            if word.endswith(".") and word[:-1].strip("()") not in _ABBREVIATIONS:
                return " ".join(words)
    return " ".join(words)


def scenario_path(name_or_path: str | Path) -> Path:
    """The file of a built-in scenario name, or the given path of a scenario file."""
    text = str(name_or_path)
    if text in scenario_names():
        return SCENARIO_DIR / f"{text}.toml"
    if text.endswith(".toml") or files.kind(text) is not None:
        return Path(text)
    raise UnknownNameError("scenario", text, scenario_names())


def resolve_extends(data: Mapping[str, Any], path: Path | None = None, *, seen: tuple[Path, ...] = (),
                    base_dir: Path | None = None, source: str | None = None) -> dict[str, Any]:
    """``extends = "NAME"`` (a built-in) or ``"FILE.toml"`` (relative to this file's folder): the base's
    tables, updated key by key with this file's; a ``[robot]`` table that chooses an arm (one of
    ``ARM_KEYS``) replaces the base's whole ``[robot]`` table (its IK seed and frames belong to the base's
    arm), and a ``[trajectory]`` or ``[environment]`` of another ``kind`` the base's table of that name, and
    another ``controller.law`` the base's gains of its own law.

    ``path`` is the file ``data`` was read from; without one (a dictionary built in Python), relative
    base files resolve against ``base_dir`` (default: the working folder) and ``source`` names the data
    in messages. ``data`` itself is not changed."""
    data = dict(data)
    folder = path.parent if path is not None else (base_dir if base_dir is not None else Path("."))
    where = str(path) if path is not None else (source or "<scenario>")
    base_name = data.pop("extends", None)
    if base_name is None:
        return data
    if not isinstance(base_name, str):
        raise ScenarioError(f"must be a scenario name or file, got {base_name!r}", source=where, key="extends")
    if base_name in scenario_names():
        base_path = SCENARIO_DIR / f"{base_name}.toml"
    elif base_name.endswith(".toml"):
        base_path = folder / base_name
    else:
        raise UnknownNameError("scenario", base_name, scenario_names(), source=f"{where}: extends")
    resolved = files.resolved(base_path)
    if resolved in seen:
        raise ScenarioError(f"extends itself through {base_name!r}", source=where, key="extends")
    base = resolve_extends(files.read_toml(base_path, ScenarioError), base_path, seen=(*seen, resolved))
    absolute_files(base, base_path.parent)  # the base's files are relative to the base's folder, not to this file's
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


#: the keys that name a file relative to their scenario file's folder: (table, key)
FILE_KEYS = (("robot", "dh"), ("robot", "urdf"), ("controller", "theta_file"), ("controller.rbf", "weights"))


def absolute_files(data: dict[str, Any], folder: Path) -> None:
    """The file keys of ``data`` (:data:`FILE_KEYS`) made absolute against ``folder``, in place: for a base's
    files, read from another folder than the file that extends it, and for a scenario written elsewhere
    (``rbfcontrol fit-task``)."""
    for table_name, key in FILE_KEYS:
        table: Any = data
        for part in table_name.split("."):
            table = table.get(part) if isinstance(table, dict) else None
        if isinstance(table, dict) and isinstance(table.get(key), str):
            table[key] = str(files.resolved(folder / table[key]))


def merge(base: dict[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with ``over``'s keys set, tables merged key by key."""
    out = dict(base)
    for key, value in over.items():
        out[key] = merge(out[key], value) if isinstance(value, Mapping) and isinstance(out.get(key), dict) \
            else value
    return out
