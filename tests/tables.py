"""DH tables the tests share: two made-up arms (one per convention) and loaders (tables and arms)."""

from __future__ import annotations

import textwrap
import warnings
from pathlib import Path

from rbfcontrol.model.dh import DHTable, PhysicallyImplausibleInertia
from rbfcontrol.model.presets import preset_names, preset_path
from rbfcontrol.model.robot import Robot

REPO_ROOT = Path(__file__).resolve().parent.parent
SEED = 20240611  # fixed seed of every random test configuration

#: A made-up standard-DH arm: base and tool transforms, non-zero offsets, tilted gravity, COMs off every
#: axis and full (off-diagonal) inertia tensors, so a wrong frame for any of them shows.
STANDARD_MADE_UP_TOML = textwrap.dedent("""\
    name = "made_up_standard"
    convention = "standard"
    gravity = [0.7, -1.3, -9.6]
    base = { xyz = [0.1, -0.2, 0.3], rpy = [0.2, -0.3, 0.5] }
    tool = { xyz = [0.02, -0.03, 0.11], rpy = [0.4, 0.1, -0.6] }

    [[link]]
    a = 0.15
    alpha_deg = 80.0
    d = 0.45
    offset_deg = 20.0
    mass = 2.5
    com = [0.03, -0.04, 0.12]
    inertia = [0.06, 0.05, 0.04, 0.005, -0.004, 0.003]

    [[link]]
    a = 0.6
    alpha = -0.4
    d = 0.12
    offset = -0.7
    mass = 1.8
    com = [-0.25, 0.02, 0.05]
    inertia = [0.02, 0.07, 0.065, -0.006, 0.002, 0.004]

    [[link]]
    a = 0.4
    alpha_deg = -90.0
    d = -0.08
    offset_deg = 35.0
    mass = 1.1
    com = [-0.15, 0.03, -0.02]
    inertia = [0.015, 0.03, 0.028, 0.002, -0.003, -0.0025]

    [[link]]
    a = 0.05
    alpha_deg = 60.0
    d = 0.2
    mass = 0.6
    com = [0.01, 0.02, -0.05]
    inertia = [0.004, 0.005, 0.003, -0.0004, 0.0003, 0.0002]
    """)

#: The same idea in Craig's modified DH (row i holds a_{i-1}, α_{i-1}).
MODIFIED_MADE_UP_TOML = textwrap.dedent("""\
    name = "made_up_modified"
    convention = "modified"
    gravity = [-0.5, 0.9, -9.7]
    base = { xyz = [-0.1, 0.25, 0.05], rpy = [-0.3, 0.2, 1.1] }
    tool = { xyz = [0.03, 0.01, 0.09], rpy = [-0.2, 0.5, 0.3] }

    [[link]]
    a = 0.05
    alpha_deg = 15.0
    d = 0.35
    offset_deg = -25.0
    mass = 3.0
    com = [0.02, 0.05, -0.1]
    inertia = [0.07, 0.06, 0.05, 0.006, 0.004, -0.005]

    [[link]]
    a = 0.1
    alpha_deg = -90.0
    d = 0.07
    offset = 0.9
    mass = 2.2
    com = [0.3, -0.01, 0.04]
    inertia = [0.025, 0.08, 0.075, 0.007, -0.003, 0.002]

    [[link]]
    a = 0.55
    alpha_deg = 30.0
    d = -0.1
    offset_deg = 40.0
    mass = 1.4
    com = [0.2, 0.03, 0.02]
    inertia = [0.012, 0.035, 0.03, -0.002, 0.0015, 0.003]

    [[link]]
    a = 0.45
    alpha_deg = 90.0
    d = 0.15
    offset_deg = -10.0
    mass = 0.7
    com = [0.0, -0.02, 0.06]
    inertia = [0.005, 0.004, 0.0035, 0.0003, -0.0004, 0.0005]
    """)

MADE_UP_TOMLS = {"made_up_standard": STANDARD_MADE_UP_TOML, "made_up_modified": MODIFIED_MADE_UP_TOML}


def table_path(name: str, folder: Path) -> Path:
    """The TOML file of a preset, or of a made-up table written into ``folder``."""
    if name in MADE_UP_TOMLS:
        path = folder / f"{name}.toml"
        path.write_text(MADE_UP_TOMLS[name])
        return path
    return preset_path(name)


def load_table(path: Path) -> DHTable:
    """``DHTable.from_toml`` without the (expected) triangle-inequality warning of published tables."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PhysicallyImplausibleInertia)
        return DHTable.from_toml(path)


def robot_of(name: str, folder: Path) -> Robot:
    """The arm of a preset or made-up table (:func:`table_path`, :func:`load_table`)."""
    return Robot.from_dh(load_table(table_path(name, folder)))


ALL_TABLES = [*preset_names(), *MADE_UP_TOMLS]


def truncated_table(name: str, n_links: int, folder: Path) -> DHTable:
    """The first ``n_links`` links of a table (a 3-joint arm for the workspace matrices)."""
    import tomllib

    with table_path(name, folder).open("rb") as fh:
        data = tomllib.load(fh)
    data["link"] = data["link"][:n_links]
    data["name"] = f"{data['name']}_{n_links}"
    return DHTable.from_dict(data, source=f"{name}[:{n_links}]")
