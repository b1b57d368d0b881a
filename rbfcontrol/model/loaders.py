"""Arms from elsewhere: example-robot-data's URDFs, and reduced models with some joints locked.

``example_robot_data_urdf(name)`` finds the URDF file and the package folder (for its ``package://``
meshes) of any robot example-robot-data's loader knows, without loading its meshes. ``reduce`` builds
Pinocchio's reduced model (``buildReducedModel``) with the locked joints held at their values: a
gripper's fingers, or any joint outside the arm.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from os.path import join
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import UnknownNameError, URDFError


@dataclass(frozen=True)
class URDFSource:
    """Where a robot's URDF lives: its file and the folders ``package://`` paths resolve against."""

    path: Path
    package_dirs: tuple[str, ...]
    free_flyer: bool = False  # the loader gives it a floating base (the model is built on a fixed one)


def example_robot_data_names() -> list[str]:
    """Every robot name example-robot-data's loader knows."""
    from example_robot_data.robots_loader import ROBOTS

    return sorted(ROBOTS)


def example_robot_data_urdf(name: str) -> URDFSource:
    """The URDF of example-robot-data's robot ``name`` (its loader's ``df_path``) and its package folder.

    Raises:
        UnknownNameError: the loader does not know ``name`` (the message lists the names it knows).
        URDFError: the robot is described by SDF only, or its files are missing.
    """
    from example_robot_data.robots_loader import ROBOTS
    from example_robot_data.utils import getModelPath

    if name not in ROBOTS:
        raise UnknownNameError("example-robot-data robot", name, ROBOTS, source="robot.example_robot_data")
    loader = ROBOTS[name]
    if not loader.urdf_filename:
        raise URDFError("is described by SDF only; rbfcontrol reads URDF", source=f"example-robot-data {name!r}")
    relative = join(loader.path, loader.urdf_subpath, loader.urdf_filename)
    try:
        model_path = loader.model_path or getModelPath(relative)
    except OSError as err:
        raise URDFError(f"its files are not installed ({err})", source=f"example-robot-data {name!r}") from err
    return URDFSource((Path(model_path) / relative).resolve(), (str(Path(model_path, "..", "..").resolve()),),
                      bool(loader.free_flyer))


def joint_id(model: pin.Model, name: str, *, source: str) -> int:
    """The id of joint ``name`` of ``model`` (Pinocchio returns ``njoints`` for an unknown name)."""
    names = list(model.names)[1:]
    if name not in names:
        raise UnknownNameError("joint", name, names, source=source)
    return int(model.getJointId(name))


def reduce(model: pin.Model, locked: Mapping[str, float], *, source: str
           ) -> tuple[pin.Model, list[int], np.ndarray]:
    """``model`` with the joints ``locked`` (name: value [rad or m], checked against the URDF before)
    held at their values: the reduced model, the locked joint ids, and the full configuration used."""
    q_full = pin.neutral(model)
    ids = []
    for name, value in locked.items():
        jid = joint_id(model, name, source=source)
        joint = model.joints[jid]
        if joint.nq == 1:
            q_full[joint.idx_q] = float(value)
        elif joint.nq > 2:  # a floating or planar base: its neutral pose (the URDF check wants value 0)
            pass
        else:  # a continuous joint (cos, sin) held at the angle ``value``
            q_full[joint.idx_q: joint.idx_q + 2] = (np.cos(float(value)), np.sin(float(value)))
        ids.append(jid)
    if not ids:
        return model, [], q_full
    try:
        reduced = pin.buildReducedModel(model, sorted(ids), q_full)
    except (ValueError, RuntimeError) as err:  # e.g. a link and a joint of the same name: frames must be unique
        raise URDFError(f"cannot lock {', '.join(locked)} (Pinocchio's reduced model refused it: {err})",
                        source=source) from err
    return reduced, sorted(ids), q_full
