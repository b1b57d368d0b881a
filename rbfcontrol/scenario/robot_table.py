"""The ``[robot]`` table (which arm: a preset, a DH file, a URDF, example-robot-data; its frames and locked
joints) and the ``[posture]`` table (the null-space posture task of a redundant arm)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import files
from .. import validate as v
from ..control.posture import DEFAULT_DAMPING_1_S, DEFAULT_STIFFNESS_1_S2
from ..errors import ScenarioError, UnknownNameError
from ..model.presets import preset_names
from .extends import ARM_KEYS
from .schema import number

_E = ScenarioError


def robot_spec(tab: Mapping[str, Any], s: str, base_dir: Path | None) -> dict[str, Any]:
    """The ``[robot]`` table, checked: exactly one of :data:`ARM_KEYS`; files resolved against ``base_dir``
    (the scenario file's folder); ``ee_frame`` and ``locked_joints`` only with a URDF."""
    robot = dict(tab)
    given = [k for k in ARM_KEYS if k in robot]
    if len(given) != 1:
        raise _E(f"give exactly one of {', '.join(repr(k) for k in ARM_KEYS)}", source=s, key="robot")
    for k in (*ARM_KEYS, "ee_frame"):
        if k in robot and not isinstance(robot[k], str):
            raise _E(f"must be a string, got {robot[k]!r}", source=s, key=f"robot.{k}")
    urdf_like = "urdf" in robot or "example_robot_data" in robot
    for k in ("ee_frame", "locked_joints"):
        if k in robot and not urdf_like:
            raise _E("goes with 'urdf' or 'example_robot_data' only (a preset or DH table ends at frame 'ee' and "
                     "has revolute joints only)", source=s, key=f"robot.{k}")
    if "preset" in robot and robot["preset"] not in preset_names():
        raise UnknownNameError("preset", robot["preset"], preset_names(), source=f"{s}: robot.preset")
    for k in ("dh", "urdf"):
        if k in robot:
            path = Path(robot[k]) if base_dir is None else files.resolved(base_dir / robot[k])
            if files.kind(path) != "file":
                raise _E(f"file not found: {files.describe(path)}", source=s, key=f"robot.{k}")
            robot[k] = str(path)
    if "locked_joints" in robot:
        locked = robot["locked_joints"]
        if not isinstance(locked, Mapping):
            raise _E(f"must be a table {{ joint = value }}, got {locked!r}", source=s, key="robot.locked_joints")
        robot["locked_joints"] = {str(name): v.real(value, source=s, key=f"robot.locked_joints.{name}", error=_E)
                                  for name, value in locked.items()}
    if "ik_seed_deg" in robot:
        robot["ik_seed_deg"] = v.vector(robot["ik_seed_deg"], None, source=s, key="robot.ik_seed_deg", error=_E)
    if "max_condition" in robot:
        robot["max_condition"] = v.real(robot["max_condition"], source=s, key="robot.max_condition", error=_E,
                                        minimum=1.0, strict_minimum=True)
    return robot


@dataclass(frozen=True)
class PostureOptions:
    """The ``[posture]`` table (redundant arms): rest posture [rad] (None: the start configuration),
    stiffness k_p [1/s²], damping k_d [1/s], gravity compensation in the null space."""

    rest_rad: np.ndarray | None = None
    stiffness_1_s2: float = DEFAULT_STIFFNESS_1_S2
    damping_1_s: float = DEFAULT_DAMPING_1_S
    gravity_compensation: bool = True


def posture(tab: Mapping[str, Any], s: str) -> PostureOptions:
    """The ``[posture]`` table."""
    rest = None
    if "rest_deg" in tab:
        rest = np.radians(v.vector(tab["rest_deg"], None, source=s, key="posture.rest_deg", error=_E))
    gravity = v.boolean(tab.get("gravity_compensation", True), source=s, key="posture.gravity_compensation", error=_E)
    return PostureOptions(rest_rad=rest,
                          stiffness_1_s2=number(tab, "stiffness", DEFAULT_STIFFNESS_1_S2, s, "posture", minimum=0.0),
                          damping_1_s=number(tab, "damping", DEFAULT_DAMPING_1_S, s, "posture", minimum=0.0),
                          gravity_compensation=gravity)
